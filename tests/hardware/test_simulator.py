"""The simulated DOFBOT over loopback TCP and a pseudo-terminal, driven by the real link client."""
import time

import numpy as np
import pytest

from twinframe.core.errors import ConfigError
from twinframe.hardware import protocols as P
from twinframe.hardware.arm.servo import servo_to_pulse
from twinframe.hardware.link import Link, LinkError
from twinframe.hardware.simulator import ImageServer, SimulatedDofbot


@pytest.fixture
def sim():
    with SimulatedDofbot(pty=True, seed_move_ms=40) as s:
        yield s


def _wait_for(pred, timeout=3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_seed_text_frames_over_tcp(sim):
    with Link(sim.tcp_url) as link:
        link.write(P.seed_frame([90, 100, 80, 90, 200, 30]))
        assert _wait_for(lambda: len(sim.received) == 1)
        time.sleep(0.1)                                   # one frame per read, as the real server wants
        link.write(b"$20190090090090090090#")            # servo 1 above 180: Arm_Lib refuses
        time.sleep(0.1)
        link.write(b"$2009009009009009009#")             # 21 characters: wrong format
        assert _wait_for(lambda: len(sim.received) == 3)
    r = sim.records()
    assert r[0]["accepted"] and r[0]["servo_deg"] == [90, 100, 80, 90, 200, 30] and r[0]["time_ms"] == 40
    assert not r[1]["accepted"] and "above range" in r[1]["note"]
    assert not r[2]["accepted"] and "incorrect command format" in r[2]["note"]
    assert _wait_for(lambda: np.allclose(sim.servo_deg(), [90, 100, 80, 90, 200, 30]))


def test_seed_server_reads_only_the_first_command_per_read(sim):
    with Link(sim.tcp_url) as link:
        link.write(P.seed_frame([90] * 6) + P.seed_frame([80] * 6))
        assert _wait_for(lambda: len(sim.received) == 1)
        time.sleep(0.05)
    assert len(sim.moves()) == 1 and sim.moves()[0] == [90] * 6
    assert "ignored" in sim.records()[0]["note"]


def test_serial_frames_on_the_pty_move_over_time_and_read_back(sim):
    model = sim.model
    target = [100, 60, 120, 45, 200, 100]
    start = sim.servo_deg()
    with Link(sim.pty_path, timeout_s=1.0) as link:
        link.write(P.move6_frame(servo_to_pulse(model, target), 400))
        time.sleep(0.15)
        mid = sim.servo_deg()
        moving = [i for i in range(6) if target[i] != start[i]]
        assert all(min(start[i], target[i]) < mid[i] < max(start[i], target[i]) for i in moving)
        assert _wait_for(lambda: np.allclose(sim.servo_deg(), target, atol=0.05))
        link.write(P.read_frame(5))
        pulse = P.decode_read_reply(link.read_frame(), 5)
        assert pulse == servo_to_pulse(model, target)[4]
        link.write(P.move6_frame([5000] + [2000] * 5, 100))        # pulse beyond servo 1's range
        link.write(bytes.fromhex("FFFC031F00"))                   # bad checksum
        assert _wait_for(lambda: len(sim.received) == 4)
    r = sim.records()
    assert [x["kind"] for x in r] == ["move6", "read", "move6", "invalid"]
    assert not r[2]["accepted"] and "outside" in r[2]["note"]
    assert "checksum" in r[3]["note"]


def test_simulator_refuses_non_loopback_and_link_reports_refused_port():
    with pytest.raises(ConfigError, match="loopback only"):
        SimulatedDofbot(tcp="0.0.0.0:6104").start()
    with SimulatedDofbot() as s:
        url = s.tcp_url
    with pytest.raises(LinkError, match="could not open the arm link"):
        Link(url, connect_retries=1, retry_backoff_s=0.01).open()


def test_read_timeout_is_reported(sim):
    with Link(sim.tcp_url, timeout_s=0.2) as link:
        link.write(P.seed_frame([90] * 6))            # the seed server never replies
        with pytest.raises(LinkError, match="no reply frame"):
            link.read_frame()


def test_image_server_sends_bytes_then_closes():
    import socket
    with ImageServer(b"\xff\xd8jpeg\xff\xd9") as srv:
        with socket.create_connection(srv.address, timeout=2) as c:
            data = b""
            while chunk := c.recv(4096):
                data += chunk
    assert data == b"\xff\xd8jpeg\xff\xd9"
