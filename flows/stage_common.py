"""Pieces several flows share: the model log output and the dispatch stage (plan, check, send)."""
from __future__ import annotations

from typing import Callable

from flows.stages import Stage
from tasks.artifacts import ModelLog


def with_log(backend, outputs: dict) -> dict:
    """Add the model log: every request and reply the backend made for this stage (none offline)."""
    exchanges = list(getattr(backend, "exchanges", []) or [])
    if hasattr(backend, "exchanges"):
        backend.exchanges.clear()
    kind = getattr(getattr(backend, "settings", None), "kind", type(backend).__name__)
    return {**outputs, "modellog": ModelLog(backend=kind, exchanges=exchanges)}


def dispatch_plan(run_cfg, motion_cfg, make_plan: Callable):
    """Plan (every pose through IK and the safety checks), then send unless it is a dry run."""
    from flows.stages import StageFailed
    from hardware.arm_model import load_arm_model
    from hardware.dispatch import DispatchConfig, DispatchError, dispatch

    arm = run_cfg.arm
    model = load_arm_model(arm.model)
    plan = make_plan(model)
    try:
        log = dispatch(plan, model, DispatchConfig(**arm.model_dump(exclude={"model"})), motion_cfg)
    except DispatchError as e:
        raise StageFailed(e, {"plan": plan, "log": e.log}) from None
    return {"plan": plan, "log": log}


def dispatch_stage(source: str, run: Callable) -> Stage:
    from hardware.dispatch import DispatchLog
    from tasks import motion
    return Stage(
        name="dispatch", run=run, outputs={"plan": motion.JointPlan, "log": DispatchLog}, inputs=(source,),
        config=motion.MotionConfig, reads=("arm",), cached=False, when="arm",
        code=("tasks.motion", "tasks.kinematics", "hardware.dispatch", "hardware.protocols", "hardware.link"),
        doc="frame or target -> checked joint plan -> the arm (dry run unless execute; never cached)")


def dispatch_summary(cfg, get) -> dict:
    log = get("dispatch.log")
    if log is None:
        return {}
    return {"dispatch": {"executed": log.executed, "completed": log.completed, "link": log.link,
                         "protocol": log.protocol, "errors": log.errors,
                         "commands": [{"pose": c["pose"], "joint_rad": c["joint_rad"], "servo_deg": c["servo_deg"],
                                       "time_ms": c["time_ms"]} for c in log.commands],
                         "sent": [f.frame for f in log.sent]}}
