"""Hostile captures: a cloud in millimetres, uniform random noise (sparse and dense), non-finite rows."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.cloud_io import load_point_cloud
from twinframe.tasks.register.prep import _main_clusters, check_cloud, prepare_cloud
from twinframe.tasks.register.stage import RegisterConfig, register
from twinframe.tasks.shapes import catalog as shapes
from twinframe.tasks.simulate.capture import (
    CaptureConfig,
    feature_samples,
    look_at_object2camera,
    simulate_capture,
    twin_feature_from_shape,
)

REPO = Path(__file__).resolve().parents[2]
DEMO_CLOUD = REPO / "configs" / "data" / "hammer_nail_capture.ply"


@pytest.fixture(scope="module")
def mug():
    obj = shapes.make_object("mug")
    twin = twin_feature_from_shape(obj, "opening")
    rng = np.random.default_rng(3)
    cap = CaptureConfig(resolution_px=(320, 240), seed=3)
    gt = obj.features["opening"]
    o2c = look_at_object2camera(obj, gt.feature2object, rng, cap,
                                feature_points=feature_samples(gt.feature2object, gt.extent_m, gt.feature_type))
    return twin, simulate_capture(obj, o2c, cap)


@pytest.mark.parametrize("scale", [1000.0, 800.0, 1300.0])
def test_a_cloud_in_millimetres_says_so(mug, scale):
    twin, cloud = mug
    with pytest.raises(PipelineError, match="this looks like millimetres: set real_object.units: mm") as err:
        register(twin, PointCloud(cloud.points * scale), RegisterConfig())
    ratio = float(re.search(r"(\d+) times the twin's", str(err.value)).group(1))
    assert 0.5 * scale < ratio < 1.5 * scale          # a one-sided view of the mug spans a little less than its twin


def test_a_metre_cloud_of_a_bigger_object_is_not_taken_for_millimetres(mug):
    twin, cloud = mug
    check_cloud(cloud.points * 2.5, 200, 2e-4, twin_size_m=0.1)      # 2.5x larger object: fine
    with pytest.raises(PipelineError, match="millimetres"):
        check_cloud(cloud.points * 1000, 200, 2e-4)                 # no twin known: an absolute size says it


@pytest.mark.parametrize("half_width_m,n", [(0.5, 20_000), (0.1, 20_000), (0.05, 50_000)])
def test_uniform_noise_says_no_object_was_found(mug, half_width_m, n):
    twin, _ = mug
    pts = np.random.default_rng(n).uniform(-half_width_m, half_width_m, (n, 3)) + [0, 0, 0.6]
    with pytest.raises(PipelineError, match="no object was found in the real cloud"):
        register(twin, PointCloud(pts), RegisterConfig())


def test_noise_checks_leave_real_captures_alone(mug):
    pts = load_point_cloud(DEMO_CLOUD)[0].points
    prepared = prepare_cloud(pts, 0.0025, 200)
    assert len(prepared.points) > 1000
    prepare_cloud(mug[1].points, 0.0025, 200)


def test_main_clusters_of_nothing_is_nothing():
    assert _main_clusters(np.zeros((0, 3)), 0.01).shape == (0,)


def test_units_mm_reads_the_same_cloud_in_metres(tmp_path):
    metres, _ = load_point_cloud(DEMO_CLOUD)
    np.save(tmp_path / "mm.npy", metres.points * 1000.0)
    mm, _ = load_point_cloud(tmp_path / "mm.npy", units="mm")
    assert np.allclose(mm.points, metres.points, rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match="expected one of m, mm"):
        load_point_cloud(DEMO_CLOUD, units="cm")


def test_units_is_a_validated_config_field(cli, tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(f"flow: feature\ntask: please put a nail in the wall\nreal_object:\n  point_cloud: {DEMO_CLOUD}\n"
                   "  units: inch\n")
    r = cli("status", cfg, timeout=60)
    assert r.returncode == 2 and "real_object.units" in r.stderr and "'m' or 'mm'" in r.stderr


@pytest.mark.slow
def test_the_cli_names_the_units_and_the_fix_works(cli, tmp_path):
    np.save(tmp_path / "mm.npy", load_point_cloud(DEMO_CLOUD)[0].points * 1000.0)
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\nreal_object:\n  point_cloud: mm.npy\n")
    r = cli("run", cfg, "--json")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "failed unexpectedly" not in r.stderr
    assert "this looks like millimetres: set real_object.units: mm" in r.stderr
    r = cli("run", cfg, "--json", "--set", "real_object.units=mm")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["frame"]["units"] == "m"


def test_dropped_non_finite_rows_are_counted_for_the_user(cli, tmp_path):
    pts = load_point_cloud(DEMO_CLOUD)[0].points[:300].copy()
    pts[:7, 1] = np.nan
    pts[7:10, 2] = np.inf
    np.save(tmp_path / "holes.npy", pts)
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\nreal_object:\n  point_cloud: holes.npy\n")
    r = cli("run", cfg, "--json", "--to", "interpret", timeout=120)
    assert r.returncode == 0, r.stderr
    assert "holes.npy: dropped 10 of 300 points with NaN or infinite coordinates" in r.stderr
    assert json.loads(r.stdout)["notes"] == ["holes.npy: dropped 10 of 300 points with NaN or infinite coordinates"]


@pytest.mark.parametrize("noise_mm", [3.0, 6.0])
def test_a_noisy_capture_is_not_taken_for_noise(noise_mm):
    obj = shapes.make_object("mug")
    gt = obj.features["opening"]
    cap = CaptureConfig(resolution_px=(320, 240), seed=2, noise_m=noise_mm / 1000.0)
    o2c = look_at_object2camera(obj, gt.feature2object, np.random.default_rng(2), cap,
                                feature_points=feature_samples(gt.feature2object, gt.extent_m, gt.feature_type))
    prepare_cloud(simulate_capture(obj, o2c, cap).points, 0.0025, 200)       # no "no object was found"
