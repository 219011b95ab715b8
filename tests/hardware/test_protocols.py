"""Wire bytes of both protocols against hand-worked examples (docs/hardware.md) and the stream framer."""
import pytest

from twinframe.hardware import protocols as P
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.arm.servo import servo_to_pulse


def test_seed_frame_is_22_characters():
    f = P.seed_frame([90, 90, 90, 90, 90, 90])
    assert f == b"$20090090090090090090#" and len(f) == P.SEED_FRAME_LEN
    assert P.seed_frame([5, 170, 25, 6, 90, 160]) == b"$20005170025006090160#"
    assert P.seed_parse(f.decode()) == [90] * 6


def test_seed_frame_refuses_what_it_cannot_carry():
    with pytest.raises(P.ProtocolError, match="whole servo degrees"):
        P.seed_frame([90.4, 90, 90, 90, 90, 90])
    with pytest.raises(P.ProtocolError, match="3 digits"):
        P.seed_frame([1000, 90, 90, 90, 90, 90])
    with pytest.raises(P.ProtocolError, match="incorrect command format"):
        P.seed_parse("$2009009009009009009#")
    assert P.seed_first_command("xx$20090090090090090090#$20...#") == "$20090090090090090090#"
    assert P.seed_first_command("#$20") is None


def test_six_servo_write_matches_hardware_md():
    pulses = servo_to_pulse(load_arm_model(), [90, 90, 90, 90, 90, 30], rounding="truncate")
    frame = P.move6_frame(pulses, 1000)
    assert frame.hex(" ").upper() == "FF FC 11 1D 07 D0 07 D0 07 D0 07 D0 05 CE 04 F2 03 E8 3E"
    assert P.move6_frame(pulses, 1000, func=0x1E)[3] == 0x1E        # the other source's function code


def test_read_torque_and_single_write_frames():
    assert P.read_frame(1).hex(" ").upper() == "FF FC 03 31 34"
    assert P.torque_frame(False).hex(" ").upper() == "FF FC 04 1A 00 1E"
    assert P.torque_frame(True).hex(" ").upper() == "FF FC 04 1A 01 1F"
    # servo 1 to pulse 2000 in 500 ms: LEN 7, FUNC 0x11, SUM = 7+0x11+0x07+0xD0+0x01+0xF4 = 0x1E4
    assert P.move1_frame(1, 2000, 500).hex(" ").upper() == "FF FC 07 11 07 D0 01 F4 E4"
    with pytest.raises(P.ProtocolError, match="12-bit"):
        P.move6_frame([2000] * 6, 5000)
    with pytest.raises(P.ProtocolError, match="servo id"):
        P.read_frame(7)


def test_read_reply_decodes_and_checks():
    reply = bytes.fromhex("FFFB060A07D03118")
    assert P.read_reply(1, 2000) == reply
    fr, = P.FrameParser().feed(reply)
    assert P.decode_read_reply(fr, 1) == 2000
    with pytest.raises(P.ProtocolError, match="servo 2"):
        P.decode_read_reply(fr, 2)
    zero, = P.FrameParser().feed(P.read_reply(3, 0))
    with pytest.raises(P.ProtocolError, match="no data"):
        P.decode_read_reply(zero, 3)


def test_frame_parser_handles_splits_garbage_and_bad_checksums():
    parser = P.FrameParser()
    stream = b"\x00\x13" + P.read_reply(1, 2000) + P.read_frame(2)[:-1] + b"\x00" + P.torque_frame(True)
    frames = []
    for i in range(0, len(stream), 3):                     # arrives in pieces
        frames += parser.feed(stream[i:i + 3])
    assert [f.func for f in frames] == [P.REPLY_READ, P.FUNC_TORQUE]
    assert any("discarded" in e for e in parser.errors)
    assert any("checksum" in e for e in parser.errors)
