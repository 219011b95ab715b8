"""Dispatch against the simulated arm: dry run, exact commands over TCP and a pty, re-checks, failures."""
import numpy as np
import pytest

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import SafetyError
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.dispatch import DispatchConfig, DispatchError, DispatchLog, dispatch
from twinframe.hardware.simulator import SimulatedDofbot
from twinframe.tasks.motion import MotionConfig, plan_from_frame

FAST = dict(read_timeout_s=0.5, settle_ms=10, seed_move_ms=20, retries=1, retry_backoff_s=0.01)


@pytest.fixture(scope="module")
def model():
    return load_arm_model()


@pytest.fixture(scope="module")
def plan(model):
    frame = FeatureFrame(feature_type="plane", origin=(0.12, 0.03, 0.04), x_axis=(1, 0, 0), y_axis=(0, 1, 0),
                         z_axis=(0, 0, 1), confidence=1.0, frame_name="base")
    return plan_from_frame(frame, model, MotionConfig(move_time_ms=20))


@pytest.fixture
def sim(model):
    with SimulatedDofbot(model=model, pty=True, seed_move_ms=20) as s:
        yield s


def test_dry_run_sends_nothing(plan, model, sim):
    log = dispatch(plan, model, DispatchConfig(link=sim.tcp_url, **FAST))
    assert not log.executed and log.sent == [] and sim.received == []
    assert len(log.frames) == len(plan.commands) and log.frames[0].startswith("$20") and len(log.frames[0]) == 22
    assert log.commands[2]["pose"] == plan.commands[2].pose
    assert DispatchLog.from_parts(log.parts()) == log


def test_seed_tcp_simulator_receives_exactly_the_plan(plan, model, sim):
    log = dispatch(plan, model, DispatchConfig(link=sim.tcp_url, protocol="seed-tcp", execute=True, **FAST))
    assert log.executed and log.completed and not log.verified            # no replies on seed-tcp
    assert sim.moves() == [c.servo_deg for c in plan.commands]
    assert [r["raw"] for r in sim.records()] == log.frames == [s.frame for s in log.sent]


def test_yahboom_serial_over_pty_with_read_back(plan, model, sim):
    cfg = DispatchConfig(link=sim.pty_path, protocol="yahboom-serial", execute=True, **FAST)
    log = dispatch(plan, model, cfg)
    assert log.completed and log.verified
    assert len(log.readbacks) == len(plan.commands) and all(r.ok for r in log.readbacks)
    moves = np.array(sim.moves())
    assert moves.shape == (len(plan.commands), 6)
    assert np.abs(moves - np.array([c.servo_deg for c in plan.commands])).max() < 0.05   # pulse resolution
    kinds = [r["kind"] for r in sim.records()]
    assert kinds[0] == "torque" and kinds.count("move6") == len(plan.commands)


def test_far_start_is_reached_through_checked_steps(plan, model):
    with SimulatedDofbot(model=model, pty=True, start_pose="upright") as sim:
        log = dispatch(plan, model, DispatchConfig(link=sim.pty_path, protocol="yahboom-serial", execute=True, **FAST))
        moves = sim.moves()
    assert log.completed
    assert [s.pose for s in log.sent if s.pose.startswith("to_start")]
    assert len(moves) > len(plan.commands)
    assert np.abs(np.array(moves[-len(plan.commands):]) - [c.servo_deg for c in plan.commands]).max() < 0.05


def test_tampered_plan_is_refused_before_any_port_opens(plan, model, sim):
    cmds = list(plan.commands)
    cmds[3] = cmds[3].model_copy(update={"servo_deg": [90.0, 10.0, 10.0, 90.0, 90.0, 180.0]})
    bad = plan.model_copy(update={"commands": cmds})
    with pytest.raises(SafetyError, match="nothing was sent"):
        dispatch(bad, model, DispatchConfig(link=sim.tcp_url, execute=True, **FAST))
    assert sim.received == []


def test_jammed_servo_fails_read_back_and_arm_is_held(plan, model, sim):
    sim.jam(3)
    cfg = DispatchConfig(link=sim.pty_path, protocol="yahboom-serial", execute=True, **FAST)
    with pytest.raises(DispatchError, match="read-back after pose .*servo 3 reports") as e:
        dispatch(plan, model, cfg)
    log = e.value.log
    assert log.executed and not log.completed and log.errors
    assert log.safe_action.startswith("holding at its present servo_deg")
    assert log.sent[-1].pose == "hold"
    assert len([s for s in log.sent if s.index >= 0]) < len(plan.commands)   # stopped mid-plan


def test_no_arm_on_the_link_is_a_clear_failure(plan, model):
    with SimulatedDofbot(model=model) as s:
        url = s.tcp_url                                                    # closed again: nobody listens
    with pytest.raises(DispatchError, match="could not open the arm link") as e:
        dispatch(plan, model, DispatchConfig(link=url, execute=True, **FAST))
    assert e.value.log.sent == [] and "none possible" in e.value.log.safe_action


@pytest.mark.parametrize("protocol,drop_after", [("seed-tcp", 3), ("yahboom-serial", 20)])
def test_dropped_connection_is_reconnected_and_every_command_arrives_once(plan, model, protocol, drop_after):
    # yahboom-serial: torque + 6 reads, then a move and 6 reads per command, so 20 drops mid-plan
    with SimulatedDofbot(model=model, seed_move_ms=20, drop_after=drop_after) as sim:
        cfg = DispatchConfig(link=sim.tcp_url, protocol=protocol, execute=True, **(FAST | {"settle_ms": 60}))
        log = dispatch(plan, model, cfg)
        moves = sim.moves()
    assert log.completed and any("reconnect" in n for n in log.notes)
    assert len(moves) == len(plan.commands)
    assert np.abs(np.array(moves) - [c.servo_deg for c in plan.commands]).max() < 0.05
