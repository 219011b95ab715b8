"""The arm model as data: loading, validation messages with YAML paths, servo mapping and pulses."""
import copy

import numpy as np
import pytest
import yaml

from twinframe.core.errors import ConfigError
from twinframe.hardware.arm.model import DEFAULT_ARM_PATH, arm_model_from_dict, load_arm_model
from twinframe.hardware.arm.servo import joint_to_servo, pulse_to_servo, quantize_servo, servo_to_joint, servo_to_pulse


@pytest.fixture(scope="module")
def raw():
    return yaml.safe_load(DEFAULT_ARM_PATH.read_text())


def test_default_model_loads_with_sources(raw):
    m = load_arm_model()
    assert m.links.d5_m == pytest.approx(0.078149 + 0.068091)
    assert all(r.source for r in m.dh) and all(j.source for j in m.joints) and all(s.source for s in m.servos)
    assert np.allclose(np.degrees(m.limits_rad[4]), [-90, 180])      # servo 5 is 0..270 deg
    assert m.dh[1].d_m == 0.0 and m.dh[0].d_m == m.links.d1_m


def test_every_problem_is_reported_with_its_yaml_path(raw):
    bad = copy.deepcopy(raw)
    bad["dh"][2]["a_m"] = "long"
    bad["joints"][1]["limits_deg"] = [10, -10]
    bad["home_pose"] = "nowhere"
    with pytest.raises(ConfigError) as e:
        arm_model_from_dict(bad, "configs/arms/broken.yaml")
    msg = str(e.value)
    assert "configs/arms/broken.yaml" in msg and "dh.2.a_m" in msg and "joints.1" in msg


def test_structure_the_ik_needs_is_checked(raw):
    bad = copy.deepcopy(raw)
    bad["dh"][3]["alpha_deg"] = 0.0
    with pytest.raises(ConfigError, match="dh.3.alpha_deg"):
        arm_model_from_dict(bad)
    bad = copy.deepcopy(raw)
    bad["home_pose"] = "nowhere"
    with pytest.raises(ConfigError, match="no pose named 'nowhere'"):
        arm_model_from_dict(bad)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_arm_model(tmp_path / "nope.yaml")


def test_servo_mapping_round_trip_with_offsets(raw):
    r = copy.deepcopy(raw)
    for j, off in zip(r["joints"], [0, 2, 2, 2, -2]):
        j["offset_deg"] = off
    m = arm_model_from_dict(r)
    q = np.radians([10.0, -20.0, 30.0, 5.0, 100.0])
    s = joint_to_servo(m, q, 150)
    assert np.allclose(s, [100, 72, 122, 97, 188, 150])
    assert np.allclose(servo_to_joint(m, s), q)
    assert np.allclose(servo_to_joint(load_arm_model(), [90] * 6), 0)


def test_pulses_match_arm_lib_examples():
    m = load_arm_model()
    six = [90, 90, 90, 90, 90, 30]
    assert servo_to_pulse(m, six, rounding="truncate").tolist() == [2000, 2000, 2000, 2000, 1486, 1266]
    assert servo_to_pulse(m, six).tolist() == [2000, 2000, 2000, 2000, 1487, 1267]     # nearest
    p = servo_to_pulse(m, [0, 0, 180, 45, 270, 180])
    assert p.tolist() == [900, 3100, 900, 2550, 3700, 3100]           # servos 2-4 mirrored
    for sid, a in ((1, 37.0), (3, 122.0), (5, 201.0)):
        pulse = servo_to_pulse(m, [a] * 6)[sid - 1]
        assert abs(pulse_to_servo(m, sid, int(pulse)) - a) < 0.1
    assert quantize_servo([89.5, 90.49, -0.5]).tolist() == [90, 90, -1]
