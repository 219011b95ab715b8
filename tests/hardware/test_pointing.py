"""The pointing flow's pieces end to end: image server -> quadrant -> centroid -> IK -> simulated arm."""
import numpy as np
import pytest

from twinframe.core.errors import PipelineError
from twinframe.hardware.arm.kinematics import fk
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.camera import capture_image
from twinframe.hardware.dispatch import DispatchConfig, dispatch
from twinframe.hardware.simulator import ImageServer, SimulatedDofbot
from twinframe.tasks.models.offline.colour_quadrant import ColourQuadrant
from twinframe.tasks.motion import MotionConfig, plan_to_point
from twinframe.tasks.simulate.wheel_images import WheelImageParams, jpeg_bytes, render_wheel
from twinframe.tasks.wheel import NOT_RECOGNIZED, WheelConfig, normalize_quadrant, quadrant_centroid

FAST = dict(read_timeout_s=0.5, settle_ms=10, seed_move_ms=20, retries=1, retry_backoff_s=0.01)


def _point(image, request, backend, model, wheel, motion):
    label = normalize_quadrant(backend.quadrant(image, request))
    target = quadrant_centroid(label, wheel)
    plan = plan_to_point(target, model, motion, normal_base=wheel.normal_base, standoff_m=wheel.standoff_m)
    return label, target, plan


def test_pointing_end_to_end_against_the_simulator():
    model, wheel, motion = load_arm_model(), WheelConfig(), MotionConfig(move_time_ms=20)
    img, truth = render_wheel(WheelImageParams(rotation_deg=10.0, cast_rgb=(1.1, 1.0, 0.85)))
    with ImageServer(jpeg_bytes(img)) as images, SimulatedDofbot(model=model, seed_move_ms=20) as arm:
        host, port = images.address
        picture = capture_image(f"{host}:{port}", timeout_s=2)
        label, target, plan = _point(picture, "point to the orange colour", ColourQuadrant(), model, wheel, motion)
        log = dispatch(plan, model, DispatchConfig(link=arm.tcp_url, protocol="seed-tcp", execute=True, **FAST))
        received = arm.wait_for_moves(len(plan.commands))
    assert label == truth.quadrant("orange") == "upper_right"
    assert log.completed and received == [c.servo_deg for c in plan.commands]
    approach = next(c for c in plan.commands if c.pose == "approach")
    tip = fk(model, np.array(approach.joint_rad))[:3, 3]
    standoff = target + wheel.standoff_m * np.asarray(wheel.normal_base)
    assert np.linalg.norm(tip - standoff) < 0.005                  # whole-degree servo resolution
    assert tip[1] < wheel.centre_base_m[1] and tip[2] > wheel.centre_base_m[2]   # right (-y) and up


def test_every_quadrant_of_the_default_wheel_is_reachable():
    model, wheel = load_arm_model(), WheelConfig()
    for label in ("upper_left", "upper_right", "lower_left", "lower_right"):
        plan = plan_to_point(quadrant_centroid(label, wheel), model, MotionConfig(), normal_base=wheel.normal_base,
                             standoff_m=wheel.standoff_m)
        assert plan.orientation_residual_deg <= MotionConfig().max_tilt_deg


class _Chatty:
    """A backend that answers outside the closed label set, as a VLM sometimes does."""

    def quadrant(self, image_rgb, request):
        return "the middle one, near the centre"


def test_answer_outside_the_label_set_is_a_clear_failure_and_nothing_moves():
    model, wheel, motion = load_arm_model(), WheelConfig(), MotionConfig(move_time_ms=20)
    img, truth = render_wheel(WheelImageParams())
    with SimulatedDofbot(model=model, seed_move_ms=20) as arm:
        cfg = DispatchConfig(link=arm.tcp_url, protocol="seed-tcp", execute=True, **FAST)

        def point_and_send(backend):                    # the whole path, the arm connected and listening
            label, _, plan = _point(img, "point to the orange colour", backend, model, wheel, motion)
            return label, plan, dispatch(plan, model, cfg)

        assert normalize_quadrant(_Chatty().quadrant(img, "point to the orange colour")) == NOT_RECOGNIZED
        with pytest.raises(PipelineError, match="not_recognized.*is not one of upper_left"):
            point_and_send(_Chatty())
        assert arm.received == []
        label, plan, log = point_and_send(ColourQuadrant())   # the same link and path reach the arm with a label
        received = arm.wait_for_moves(len(plan.commands))
    assert label == truth.quadrant("orange") and log.completed
    assert received == [c.servo_deg for c in plan.commands] and len(received) >= 3
    assert [r.kind for r in arm.received] == ["move6"] * len(received)   # nothing else arrived before
