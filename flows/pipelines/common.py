"""The dispatch stage several flows share: plan, check, send."""
from __future__ import annotations

from typing import Callable

from twinframe.flows.engine.stage import Stage, StageFailed
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.arm.safety import JointPlan, MotionConfig
from twinframe.hardware.dispatch import DispatchConfig, DispatchError, DispatchLog, dispatch


def dispatch_plan(run_cfg, motion_cfg, make_plan: Callable):
    """Plan (every pose through IK and the safety checks), then send unless it is a dry run."""
    arm = run_cfg.arm
    model = load_arm_model(arm.model)
    plan = make_plan(model)
    try:
        log = dispatch(plan, model, DispatchConfig(**arm.model_dump(exclude={"model"})), motion_cfg)
    except DispatchError as e:
        raise StageFailed(e, {"plan": plan, "log": e.log}) from None
    return {"plan": plan, "log": log}


def dispatch_stage(source: str, run: Callable) -> Stage:
    return Stage(
        name="dispatch", run=run, outputs={"plan": JointPlan, "log": DispatchLog}, inputs=(source,),
        config=MotionConfig, reads=("arm",), cached=False, when="arm",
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
