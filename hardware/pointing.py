"""The interactive pointing session for students (seed 001, Table 3): one picture, then a prompt loop
request -> quadrant -> centroid -> IK -> dispatch; an answer outside the closed label set is
"not recognized" and the student is asked again."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from flows.errors import HardwareError, SafetyError
from hardware.arm_model import ArmModel
from hardware.camera import capture_image
from hardware.dispatch import DispatchConfig, DispatchLog, dispatch
from tasks.models.base import QuadrantBackend
from tasks.motion import JointPlan, MotionConfig, plan_to_point
from tasks.wheel import NOT_RECOGNIZED, QUADRANT_LABELS, WheelConfig, normalize_quadrant, quadrant_centroid

_STOP = {"", "q", "quit", "exit", "bye", "salir"}


@dataclass(frozen=True)
class PointResult:
    request: str
    answer: str                          # the backend's own words
    quadrant: str                        # a label of QUADRANT_LABELS or NOT_RECOGNIZED
    target_base: Optional[np.ndarray] = None   # (3,) m, the quadrant's centroid
    plan: Optional[JointPlan] = None
    log: Optional[DispatchLog] = None


def point_once(image_rgb: np.ndarray, request: str, backend: QuadrantBackend, model: ArmModel,
               wheel: WheelConfig = WheelConfig(), motion: MotionConfig = MotionConfig(),
               arm: Optional[DispatchConfig] = None) -> PointResult:
    """One request. NOT_RECOGNIZED comes back as a result (nothing planned or sent); a target the arm
    cannot reach raises SafetyError; a failing arm raises DispatchError. arm None: plan only."""
    answer = backend.quadrant(image_rgb, request)
    label = normalize_quadrant(answer)
    if label == NOT_RECOGNIZED:
        return PointResult(request, str(answer), NOT_RECOGNIZED)
    target = quadrant_centroid(label, wheel)
    plan = plan_to_point(target, model, motion, normal_base=wheel.normal_base, standoff_m=wheel.standoff_m)
    log = dispatch(plan, model, arm, motion) if arm is not None else None
    return PointResult(request, str(answer), label, target, plan, log)


def prompt_loop(image_source, first_request: Optional[str], backend: QuadrantBackend, model: ArmModel,
                wheel: WheelConfig = WheelConfig(), motion: MotionConfig = MotionConfig(),
                arm: Optional[DispatchConfig] = None, ask: Callable[[str], str] = input,
                say: Callable[[str], None] = print, recapture: bool = False, max_turns: int = 1000) -> list[PointResult]:
    """`twinframe point "point to the orange colour" --image wheel.jpg`: serve requests until an empty
    line, "quit" or end of input. image_source: a path, a camera index or HOST:6103 (hardware.camera)."""
    image = capture_image(image_source)
    results: list[PointResult] = []
    request = first_request
    for _ in range(max_turns):
        if request is None:
            try:
                request = ask("what should the arm point to? (empty line to stop) > ")
            except EOFError:
                break
        if request.strip().lower() in _STOP:
            break
        if recapture and results:
            image = capture_image(image_source)
        try:
            res = point_once(image, request, backend, model, wheel, motion, arm)
        except SafetyError as e:
            say(f"cannot point there: {e}")
            request = None
            continue
        except HardwareError as e:
            say(f"the arm failed: {e}")
            break
        results.append(res)
        if res.quadrant == NOT_RECOGNIZED:
            say(f"not recognized: the answer {res.answer!r} is none of {', '.join(QUADRANT_LABELS)}. "
                f"Please ask again, naming a colour on the wheel (for example: point to the orange colour).")
        else:
            t = ", ".join(f"{v:.3f}" for v in res.target_base)
            what = "sent to the arm" if res.log is not None and res.log.executed else "planned (dry run)"
            say(f"{res.quadrant.replace('_', ' ')}: pointing at [{t}] m in the base frame, "
                f"{len(res.plan.commands)} commands {what}")
        request = None
    return results
