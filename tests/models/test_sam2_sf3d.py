"""sam2 and sf3d: the glue tested with stand-ins, the real packages when installed (skipped otherwise)."""
from __future__ import annotations

import importlib.machinery
import os
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from tests.models.fake_providers import FakeProvider, Reply, refused_url
from twinframe.core.artifacts import CandidateScore, Detections, Masks, Scores, TwinSet, ViewBox
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.models.foundation.sam2_backend import Sam2Segmenter
from twinframe.tasks.models.foundation.sf3d_backend import Sf3dReconstructor, framed_rgba, project


def _module(name, **attrs):
    m = types.ModuleType(name)
    m.__spec__ = importlib.machinery.ModuleSpec(name, None)
    m.__dict__.update(attrs)
    return m


class _FakePredictor:
    """SAM2ImagePredictor's interface: set_image, then predict(box=...) -> (masks, ious, low-res logits)."""

    def __init__(self, model, mask_threshold=0.0):
        self.model = model

    def set_image(self, image):
        assert image.dtype == np.uint8 and image.ndim == 3
        self.shape = image.shape[:2]

    def predict(self, box, multimask_output, return_logits):
        x0, y0, x1, y1 = np.round(box[0]).astype(int)
        logits = np.full((3, *self.shape), -5.0, np.float32)
        logits[1, y0:y1, x0:x1] = 5.0                     # the second of three masks fills the box
        return logits, np.array([0.2, 0.9, 0.5]), None


@pytest.fixture
def fake_sam2(monkeypatch):
    built = []
    build = _module("sam2.build_sam", build_sam2=lambda cfg, ckpt, device: built.append((cfg, ckpt, device)) or "m")
    pred = _module("sam2.sam2_image_predictor", SAM2ImagePredictor=_FakePredictor)
    for m in (_module("torch"), _module("sam2"), build, pred):
        monkeypatch.setitem(sys.modules, m.__name__, m)
    return built


def test_sam2_glue_keeps_the_best_mask_per_box(fake_sam2, tmp_path, twins):
    ckpt = tmp_path / "sam2.1_hiera_small.pt"
    ckpt.write_bytes(b"weights")
    seg = Sam2Segmenter(Sam2Segmenter.Settings(checkpoint=ckpt))
    det = Detections(query="q", boxes=[ViewBox(view=0, box_xyxy=(4, 8, 20, 24), confidence=1),
                                       ViewBox(view=1, box_xyxy=None, reason="hidden")])
    masks = seg.segment(twins, det)
    assert masks.masks[0].sum() == 16 * 16 and masks.masks[0][8, 4] and not masks.masks[0][7, 4]
    assert masks.masks[1] is None and "hidden" in masks.reasons[1] and "predicted IoU 0.90" in masks.reasons[0]
    assert fake_sam2 == [("configs/sam2.1/sam2.1_hiera_s.yaml", str(ckpt), "cpu")]
    assert len(Sam2Segmenter.fingerprint_settings(seg.settings)) == 16


def test_sam2_missing_package_or_checkpoint_is_a_clear_config_error(fake_sam2, tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="checkpoint .*was not found"):
        Sam2Segmenter(Sam2Segmenter.Settings(checkpoint=tmp_path / "nope.pt"))
    with pytest.raises(ConfigError, match="checkpoint is not set"):
        Sam2Segmenter(Sam2Segmenter.Settings())
    monkeypatch.delitem(sys.modules, "sam2")
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "sam2" else object())
    with pytest.raises(ConfigError, match=r"pip install 'twinframe\[sam2\]'"):
        Sam2Segmenter(Sam2Segmenter.Settings(checkpoint=tmp_path / "nope.pt"))


@pytest.mark.skipif(importlib.util.find_spec("sam2") is None,
                    reason="the sam2 package is not installed (pip install 'twinframe[sam2]')")
def test_sam2_real_checkpoint(twins):
    ckpt = os.environ.get("TWINFRAME_SAM2_CHECKPOINT")
    if not ckpt or not Path(ckpt).is_file():
        pytest.skip("set TWINFRAME_SAM2_CHECKPOINT to a SAM 2 checkpoint file (and TWINFRAME_SAM2_CONFIG to its config)")
    cfg = os.environ.get("TWINFRAME_SAM2_CONFIG", "configs/sam2.1/sam2.1_hiera_s.yaml")
    seg = Sam2Segmenter(Sam2Segmenter.Settings(checkpoint=Path(ckpt), model_cfg=cfg))
    masks = seg.segment(twins, Detections(query="q", boxes=[ViewBox(view=0, box_xyxy=(2, 6, 22, 26))]))
    assert masks.masks[0] is not None and masks.masks[0][16, 12]


# ---------------------------------------------------------------------- sf3d

A = 0.378            # half-size of a cube that fills 85% of SF3D's framed view from 1.6 units away


def _cube_glb() -> bytes:
    import trimesh
    v, f = trimesh.remesh.subdivide_to_size(*(lambda b: (b.vertices, b.faces))(trimesh.creation.box([2 * A] * 3)),
                                            max_edge=0.04)
    return trimesh.Trimesh(v, f).export(file_type="glb")


def _one_view(size=96):
    rgb = np.full((size, size, 3), 255, np.uint8)
    rgb[24:72, 24:72] = (90, 90, 100)                  # the object as the twin image shows it
    mask = np.zeros((size, size), bool)
    mask[24:72, 24:46] = True                          # the feature: the object's left part in the image
    from tests.models.conftest import tiny_twins
    base = tiny_twins(1, size)
    twins = TwinSet((type(base.views[0])(rgb, base.views[0].camera),), base.scene)
    scores = Scores(candidates=[CandidateScore(view=0, score=1.0, reason="r")], chosen=0, backend="t",
                    **({"feature_type": "plane"} if "feature_type" in Scores.model_fields else {}))
    return twins, Masks((mask,), ("",), "t"), scores


def test_framing_matches_sf3d_resize_foreground():
    alpha = np.zeros((96, 96), bool)
    alpha[24:72, 30:60] = True
    rgba, (x0, y0, side) = framed_rgba(np.zeros((96, 96, 3), np.uint8), alpha, 0.85)
    assert side == int(47 / 0.85) and rgba.shape == (side, side, 4)
    ys, xs = np.nonzero(rgba[..., 3])
    assert abs((xs.min() + xs.max()) / 2 - side / 2) <= 1 and abs((ys.min() + ys.max()) / 2 - side / 2) <= 1
    # a point at the origin of SF3D's frame projects to the square's centre
    assert project(np.zeros((1, 3)), (x0, y0, side), 40, 1.6)[0] == pytest.approx([x0 + side / 2, y0 + side / 2])


@pytest.mark.skipif("feature_type" not in Scores.model_fields, reason="Scores has no feature_type field yet")
def test_sf3d_endpoint_mesh_is_labelled_by_projecting_the_mask():
    glb = _cube_glb()
    with FakeProvider("plain", lambda r: Reply(200, glb, {"content-type": "model/gltf-binary"})) as fake:
        rec = Sf3dReconstructor(Sf3dReconstructor.Settings(endpoint=fake.base_url + "/generate", backoff_s=0.01))
        twins, masks, scores = _one_view()
        feat = rec.reconstruct(twins, masks, scores)
    (req,) = fake.requests
    assert req.path == "/generate" and b'name="file"' in req.raw and b"\x89PNG" in req.raw
    v, lab = feat.mesh.vertices, feat.mesh.part
    assert 10 < lab.sum() < len(v) / 2
    front = v[lab == 1]
    assert np.allclose(front[:, 2], -A, atol=1e-6)     # only the face the camera sees
    assert (front[:, 0] > -0.02).all()                 # the image's left is +x in SF3D's frame
    assert feat.feature_type == "plane" and feat.view == 0 and feat.backend == "sf3d"
    assert rec.exchanges[0]["reply"]["glb"]["bytes"] == len(glb)


@pytest.mark.skipif("feature_type" not in Scores.model_fields, reason="Scores has no feature_type field yet")
def test_sf3d_endpoint_failures():
    twins, masks, scores = _one_view()
    with FakeProvider("plain", lambda r: Reply(200, b"not a glb", {"content-type": "model/gltf-binary"})) as fake:
        with pytest.raises(PipelineError, match="not a GLB mesh"):
            Sf3dReconstructor(Sf3dReconstructor.Settings(endpoint=fake.base_url + "/generate")).reconstruct(
                twins, masks, scores)
    far = _cube_glb()
    import trimesh
    shifted = trimesh.load(__import__("io").BytesIO(far), file_type="glb", force="mesh")
    shifted.apply_translation([3.0, 0, 0])                # a mesh that does not line up with the image
    with FakeProvider("plain", lambda r: Reply(200, shifted.export(file_type="glb"))) as fake:
        with pytest.raises(PipelineError, match="does not line up"):
            Sf3dReconstructor(Sf3dReconstructor.Settings(endpoint=fake.base_url + "/generate")).reconstruct(
                twins, masks, scores)
    s = Sf3dReconstructor.Settings(endpoint=refused_url() + "/generate", max_retries=1, backoff_s=0.01)
    with pytest.raises(PipelineError, match="could not connect"):
        Sf3dReconstructor(s).reconstruct(twins, masks, scores)


def test_sf3d_settings_problems(tmp_path):
    with pytest.raises(ConfigError, match="exactly one of checkpoint"):
        Sf3dReconstructor(Sf3dReconstructor.Settings())
    if importlib.util.find_spec("sf3d") is not None:
        with pytest.raises(ConfigError, match="has no config.yaml or model.safetensors"):
            Sf3dReconstructor(Sf3dReconstructor.Settings(checkpoint=tmp_path))
    else:
        with pytest.raises(ConfigError, match="stable-fast-3d"):
            Sf3dReconstructor(Sf3dReconstructor.Settings(checkpoint=tmp_path))


@pytest.mark.skipif(importlib.util.find_spec("sf3d") is None,
                    reason="the sf3d package is not installed (it comes from the Stable Fast 3D repository)")
def test_sf3d_real_checkpoint():
    ckpt = os.environ.get("TWINFRAME_SF3D_CHECKPOINT")
    if not ckpt or not (Path(ckpt) / "model.safetensors").is_file():
        pytest.skip("set TWINFRAME_SF3D_CHECKPOINT to a folder with SF3D's config.yaml and model.safetensors")
    twins, masks, scores = _one_view(256)
    feat = Sf3dReconstructor(Sf3dReconstructor.Settings(checkpoint=Path(ckpt))).reconstruct(twins, masks, scores)
    assert feat.mesh.part.sum() > 0
