"""The DAGs, declared once with explicit edges: which stage feeds which, with what config and backend.

Each stage's `run` adapter only unpacks named inputs and calls the pure function in `tasks/`.
"""
from __future__ import annotations

from typing import Any, Callable, Optional

from twinframe.core.artifacts import (
    Detections,
    FeatureFrame,
    Masks,
    ModelLog,
    Picture,
    Pictures,
    PointCloud,
    Scores,
    TaskSpec,
    TwinFeature,
    TwinSet,
)
from twinframe.flows.engine.runner import FlowDef
from twinframe.flows.engine.stage import Stage
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines import slots as backends
from twinframe.flows.pipelines.capture_input import pick_of, read_capture
from twinframe.flows.pipelines.common import dispatch_stage, dispatch_summary
from twinframe.flows.pipelines.config import RealObject, TwinMesh, arm_config_model
from twinframe.flows.pipelines.modellog import with_log
from twinframe.tasks import detect as detect_mod
from twinframe.tasks import frame as frame_mod
from twinframe.tasks import interpret as interpret_mod
from twinframe.tasks import isolate as isolate_mod
from twinframe.tasks import motion as motion_mod
from twinframe.tasks import reconstruct as reconstruct_mod
from twinframe.tasks import score as score_mod
from twinframe.tasks import segment as segment_mod
from twinframe.tasks import twin as twin_mod
from twinframe.tasks.frame_gate import refuse_unsure, weigh_evidence
from twinframe.tasks.register import stage as register_mod


def _run_interpret(inputs, cfg, backend, run_cfg):
    return with_log(backend, {"taskspec": interpret_mod.interpret(run_cfg.task, cfg, backend)})


INTERPRET = Stage(
    name="interpret", run=_run_interpret, outputs={"taskspec": TaskSpec, "modellog": ModelLog},
    config=interpret_mod.InterpretConfig, slot="interpret", reads=("task",),
    doc="request text -> TaskSpec (objects, action, feature type, the two prompts)")


def _run_twin(inputs, cfg, backend, run_cfg):
    twins = twin_mod.make_twins(inputs["interpret.taskspec"], cfg, backend, user=inputs.get("input.twin_mesh"))
    return with_log(backend, {"twins": twins})


TWIN = Stage(
    name="twin", run=_run_twin, outputs={"twins": TwinSet, "modellog": ModelLog},
    inputs=("interpret.taskspec",), optional_inputs=("input.twin_mesh",), config=twin_mod.TwinConfig, slot="twin",
    doc="TaskSpec (+ the user's twin mesh) -> four twin images (+ depth, cameras, part ids)")


def _run_detect(inputs, cfg, backend, run_cfg):
    dets = detect_mod.detect(inputs["twin.twins"], inputs["interpret.taskspec"], cfg, backend)
    return with_log(backend, {"detections": dets})


DETECT = Stage(
    name="detect", run=_run_detect, outputs={"detections": Detections, "modellog": ModelLog},
    inputs=("twin.twins", "interpret.taskspec"), config=detect_mod.DetectConfig, slot="detect",
    doc="twin images + relation query -> a box per image (or why there is none)")


def _run_segment(inputs, cfg, backend, run_cfg):
    return with_log(backend, {"masks": segment_mod.segment(inputs["twin.twins"], inputs["detect.detections"], cfg, backend)})


SEGMENT = Stage(
    name="segment", run=_run_segment, outputs={"masks": Masks, "modellog": ModelLog},
    inputs=("twin.twins", "detect.detections"), config=segment_mod.SegmentConfig, slot="segment",
    doc="image + box -> a mask per image")


def _run_score(inputs, cfg, backend, run_cfg):
    from twinframe.tasks.pictures.overlays import contact_sheet, overlay

    twins, dets, masks = inputs["twin.twins"], inputs["detect.detections"], inputs["segment.masks"]
    scores = score_mod.score(twins, masks, inputs["interpret.taskspec"], cfg, backend)
    by_view = {c.view: c for c in scores.candidates}
    boxes = {b.view: b for b in dets.boxes}
    overlays = Pictures(tuple(
        overlay(v, boxes.get(i), masks.masks[i], by_view.get(i), chosen=(i == scores.chosen), name=f"overlay_{i}")
        for i, v in enumerate(twins.views)))
    return with_log(backend, {"scores": scores, "overlays": overlays,
                              "sheet": contact_sheet(twins, dets, masks, scores)})


SCORE = Stage(
    name="score", run=_run_score,
    outputs={"scores": Scores, "overlays": Pictures, "sheet": Picture, "modellog": ModelLog},
    inputs=("twin.twins", "detect.detections", "segment.masks", "interpret.taskspec"),
    config=score_mod.ScoreConfig, slot="score",
    doc="candidates -> a score and reason each, the chosen view, pictures of all four")


def _run_reconstruct(inputs, cfg, backend, run_cfg):
    feat = reconstruct_mod.reconstruct(inputs["twin.twins"], inputs["segment.masks"], inputs["score.scores"],
                                       cfg, backend)
    return with_log(backend, {"twin_feature": feat})


RECONSTRUCT = Stage(
    name="reconstruct", run=_run_reconstruct, outputs={"twin_feature": TwinFeature, "modellog": ModelLog},
    inputs=("twin.twins", "segment.masks", "score.scores"), config=reconstruct_mod.ReconstructConfig,
    slot="reconstruct",
    doc="chosen image + mask -> twin mesh with the feature labelled, feature points (twin frame)")


def _run_isolate(inputs, cfg, backend, run_cfg):
    from twinframe.tasks.pictures.scene import isolation_picture

    ro = run_cfg.real_object
    obj, iso = isolate_mod.isolate(inputs["input.cloud"], inputs["reconstruct.twin_feature"], inputs["input.camera"],
                                   pick_of(ro), cfg, ro.sensor_pose, inputs["interpret.taskspec"].tool_length_m)
    return {"object": obj, "isolation": iso, "picture": isolation_picture(iso, ro.sensor_pose)}


ISOLATE = Stage(
    name="isolate", run=_run_isolate,
    outputs={"object": PointCloud, "isolation": isolate_mod.Isolation, "picture": Picture},
    inputs=("input.cloud", "input.camera", "reconstruct.twin_feature", "interpret.taskspec"),
    config=isolate_mod.IsolateConfig,
    reads=("real_object.pick", "real_object.sensor_pose"),
    doc="real cloud or scene -> the task's object (support plane removed, objects clustered, the twin's match chosen)")


def _run_register(inputs, cfg, backend, run_cfg):
    pose = run_cfg.real_object.sensor_pose
    if pose is not None:
        cfg = cfg.model_copy(update={"sensor2cloud": tuple(tuple(r) for r in pose)})
    reg = register_mod.register(inputs["reconstruct.twin_feature"], inputs["isolate.object"], cfg)
    return {"registration": reg}


REGISTER = Stage(
    name="register", run=_run_register, outputs={"registration": register_mod.Registration},
    inputs=("reconstruct.twin_feature", "isolate.object"), config=register_mod.RegisterConfig,
    reads=("real_object.sensor_pose",),
    doc="twin + real cloud -> twin2cloud transforms, fitness, RMSE, the labelled real cloud")


def _run_frame(inputs, cfg, backend, run_cfg):
    from twinframe.tasks.pictures.frame import frame_picture

    reg, twin, spec = inputs["register.registration"], inputs["reconstruct.twin_feature"], inputs["interpret.taskspec"]
    frame = frame_mod.fit_frame(reg, spec.feature_type, cfg, twin)
    pinned = frame_mod.tip_pinned(reg, spec.feature_type, cfg, twin)     # found on the real points themselves
    frame = weigh_evidence(frame, reg, 0.0 if pinned else cfg.min_feature_coverage, cfg.unseen_face)
    frame = refuse_unsure(frame, cfg.min_confidence, spec.feature)
    return {"frame": frame, "picture": frame_picture(reg, frame)}


FRAME = Stage(
    name="frame", run=_run_frame, outputs={"frame": FeatureFrame, "picture": Picture},
    inputs=("register.registration", "reconstruct.twin_feature", "interpret.taskspec"),
    config=frame_mod.FrameConfig,
    doc="labelled real cloud + feature type -> the task frame, and a picture of it")


def _run_frame_dispatch(inputs, cfg, backend, run_cfg):
    from twinframe.flows.pipelines.common import dispatch_plan
    return dispatch_plan(run_cfg, cfg, lambda model: motion_mod.plan_from_frame(inputs["frame.frame"], model, cfg))


def _feature_ingest(cfg, store: ArtifactStore) -> dict[str, str]:
    """The real object's capture and the user's twin mesh, each read once per run and stored as an artifact."""
    out: dict[str, str] = {}
    if cfg.twin is not None:
        from twinframe.tasks.mesh_io import load_twin_mesh
        user = load_twin_mesh(cfg.twin.mesh, cfg.twin.mesh_units, cfg.twin.feature_points)
        out["input.twin_mesh"] = store.put_artifact(user, meta={"stage": "input", "output": "twin_mesh"})
    if cfg.real_object is None:
        return out
    cloud, camera = read_capture(cfg.real_object)
    return out | {"input.cloud": store.put_artifact(cloud, meta={"stage": "input", "output": "cloud"}),
                  "input.camera": store.put_artifact(camera, meta={"stage": "input", "output": "camera"})}


def _feature_summary(cfg, get: Callable[[str], Any]) -> dict:
    out: dict = {}
    spec = get("interpret.taskspec")
    if spec is not None:
        out["task"] = {"request": spec.request, "tool": spec.tool, "target": spec.target,
                       "action": spec.action, "feature_type": spec.feature_type, "feature": spec.feature,
                       "task_id": spec.task_id}
    frame = get("frame.frame")
    if frame is not None:
        out["frame"] = frame.model_dump(mode="json")
    out |= dispatch_summary(cfg, get)
    return out


FEATURE = FlowDef(
    name="feature",
    stages=(INTERPRET, TWIN, DETECT, SEGMENT, SCORE, RECONSTRUCT, ISOLATE, REGISTER, FRAME, dispatch_stage("frame.frame", _run_frame_dispatch)),
    slots=backends.FEATURE_SLOTS,
    ingest=_feature_ingest,
    summarize=_feature_summary,
    extra_fields={"real_object": (Optional[RealObject], None), "twin": (Optional[TwinMesh], None),
                  "arm": (Optional[arm_config_model()], None)},
    input_hints={"input.cloud": "real_object.point_cloud (a PLY, PCD, XYZ or NPY capture in metres, or set real_object.units: mm) or real_object.depth",
                 "input.camera": "real_object.point_cloud or real_object.depth"},
)

