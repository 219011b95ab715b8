# Yahboom DOFBOT (5 joints + gripper) as data: link lengths, DH rows, joint limits, servo mapping and
# named poses. Every number says where it came from. Units: metres, degrees (field names say which).
#
# Conventions
#   base frame: the vendor URDF's base_link (jimdinunzio/dofbot_ros2 dofbot_description/urdf/dofbot.urdf):
#     origin on the table under the base-yaw axis, z up, x forward (the way the arm faces at servo 1 = 90).
#   joint angles: the pointing paper's theta_i (Table 1), in radians in code, degrees here.
#     All zero = the arm standing straight up (Yahboom's "upright" pose, every servo at 90).
#   tool point: the gripper's tool point, d5 past the wrist centre along the tool z axis
#     (the pointing direction / approach axis).
#   servo <-> joint: joint_deg = sign * (servo_deg - zero_servo_deg - offset_deg).
#     With the URDF's own convention q = s * (servo - 90 - offset) (s = +1 for servos 1 and 5, -1 for 2, 3, 4)
#     and theta1 = q1, theta2..4 = -q2..4, theta5 = q5 (docs/hardware.md), every joint here has sign +1.
#     offset_deg is the calibration of one unit (0 = Yahboom's SimulateToArm convention servo = q + 90;
#     one measured unit had 0/+2/+2/+2/-2 degrees, jimdinunzio/dofbot_ros2).

name: yahboom-dofbot
schema_version: 1

links:
  d1_m: &d1 0.1255      # table to shoulder axis: URDF base->joint1 0.0925 + 0.033 (CAD 0.1255; one unit measured 0.1075)
  a2_m: &a2 0.08285     # shoulder to elbow: URDF joint2->joint3
  a3_m: &a3 0.08285     # elbow to wrist pitch: URDF joint3->joint4
  d5_m: &d5 0.14624     # wrist centre to tool point: URDF 0.078149 (pitch to roll frame) + 0.068091 (roll frame to tool point)
  source: >-
    vendor URDF (jimdinunzio/dofbot_ros2 dofbot_description/urdf/dofbot.urdf) as summarised in
    docs/hardware.md; the pointing paper's DH form with these lengths reproduces the URDF tool point, dropping
    sub-millimetre lateral offsets (error up to 4.9 mm). Viam's coarse model (viamrobotics/rdk
    components/arm/yahboom/dofbot.json) has d1 0.115, a2 = a3 = a4 = 0.08285.

# Standard DH, the pointing paper's Table 1 (Symmetry 2025, 17, 1756, Section 3.1):
# DH theta = joint angle + theta_offset_deg; then d along z, a along x, alpha about x.
dh:
  - {joint: 1, theta_offset_deg: 0.0,  d_m: *d1, a_m: 0.0, alpha_deg: 90.0, source: "the pointing paper's Table 1 row 1 (theta1, d1, 0, 90 deg)"}
  - {joint: 2, theta_offset_deg: 90.0, d_m: 0.0, a_m: *a2, alpha_deg: 0.0,  source: "the pointing paper's Table 1 row 2 (theta2 + 90 deg, 0, a2, 0)"}
  - {joint: 3, theta_offset_deg: 0.0,  d_m: 0.0, a_m: *a3, alpha_deg: 0.0,  source: "the pointing paper's Table 1 row 3 (theta3, 0, a3, 0)"}
  - {joint: 4, theta_offset_deg: 90.0, d_m: 0.0, a_m: 0.0, alpha_deg: 90.0, source: "the pointing paper's Table 1 row 4 (theta4 + 90 deg, 0, 0, 90 deg)"}
  - {joint: 5, theta_offset_deg: 0.0,  d_m: *d5, a_m: 0.0, alpha_deg: 0.0,  source: "the pointing paper's Table 1 row 5 (theta5, d5, 0, 0)"}

joints:
  - name: base_yaw
    servo: 1
    sign: 1
    zero_servo_deg: 90.0     # Yahboom SimulateToArm: servo = q + 90
    offset_deg: 0.0          # calibration (jimdinunzio measured 0)
    limits_deg: [-90.0, 90.0]
    source: "servo 1 takes 0..180 deg (Arm_Lib); URDF -1.9024..+1.8850 rad is wider, only 0..180 servo degrees are usable"
  - name: shoulder
    servo: 2
    sign: 1
    zero_servo_deg: 90.0
    offset_deg: 0.0          # calibration (jimdinunzio measured +2)
    limits_deg: [-89.95, 89.95]
    source: "URDF +-1.57 rad (= +-89.95 deg), inside servo 2's 0..180 deg"
  - name: elbow
    servo: 3
    sign: 1
    zero_servo_deg: 90.0
    offset_deg: 0.0          # calibration (jimdinunzio measured +2)
    limits_deg: [-89.95, 89.95]
    source: "URDF +-1.57 rad (= +-89.95 deg), inside servo 3's 0..180 deg"
  - name: wrist_pitch
    servo: 4
    sign: 1
    zero_servo_deg: 90.0
    offset_deg: 0.0          # calibration (jimdinunzio measured +2)
    limits_deg: [-89.95, 89.95]
    source: "URDF +-1.57 rad (= +-89.95 deg), inside servo 4's 0..180 deg"
  - name: wrist_roll
    servo: 5
    sign: 1
    zero_servo_deg: 90.0
    offset_deg: 0.0          # calibration (jimdinunzio measured -2)
    limits_deg: [-90.0, 180.0]
    source: "servo 5 takes 0..270 deg (Arm_Lib), so -90..180 deg about servo 90; the URDF's +-1.57 rad is narrower and not used for the roll"

# Bus servos (YB-SD15M). pulse_us = pulse_min_us + pulse_span_us * a / range_deg[1], where
# a = angle, mirrored (a -> range_deg[1] - a) first for servos 2, 3, 4 (Arm_Lib).
servos:
  - {id: 1, range_deg: [0.0, 180.0], pulse_min_us: 900, pulse_span_us: 2200, mirrored: false, source: "Arm_Lib: pulse = 900 + 2200 * a / 180"}
  - {id: 2, range_deg: [0.0, 180.0], pulse_min_us: 900, pulse_span_us: 2200, mirrored: true,  source: "Arm_Lib: mirrored a -> 180 - a, then 900 + 2200 * a / 180"}
  - {id: 3, range_deg: [0.0, 180.0], pulse_min_us: 900, pulse_span_us: 2200, mirrored: true,  source: "Arm_Lib: mirrored a -> 180 - a, then 900 + 2200 * a / 180"}
  - {id: 4, range_deg: [0.0, 180.0], pulse_min_us: 900, pulse_span_us: 2200, mirrored: true,  source: "Arm_Lib: mirrored a -> 180 - a, then 900 + 2200 * a / 180"}
  - {id: 5, range_deg: [0.0, 270.0], pulse_min_us: 380, pulse_span_us: 3320, mirrored: false, source: "Arm_Lib: pulse = 380 + 3320 * a / 270"}
  - {id: 6, range_deg: [0.0, 180.0], pulse_min_us: 900, pulse_span_us: 2200, mirrored: false, source: "Arm_Lib: pulse = 900 + 2200 * a / 180"}

gripper:
  servo: 6
  pointing_deg: 180.0        # closed, as the pointing paper's client points (RuedaColorEs.py sends 180)
  source: "the pointing paper's code (Human-Computer-Interaction-Lab-IHCLab/vlm_robotics RuedaColorEs.py)"

# Named poses, six servo angles [s1..s6] in degrees.
poses:
  upright:
    servo_deg: [90, 90, 90, 90, 90, 90]
    source: "Yahboom's upright pose seen in public code (every joint angle 0 here)"
  seed_ready:
    servo_deg: [80, 130, 25, 10, 90, 130]
    source: "the pointing paper's MainRobot.py, first pose at start-up"
  seed_rest:
    servo_deg: [95, 170, 5, 4, 90, 160]
    source: "the pointing paper's MainRobot.py, second pose at start-up (camera view)"
  home:
    servo_deg: [95, 150, 25, 6, 90, 160]
    source: "the pointing paper's RuedaColorEs.py, the pose sent after every pointing move"
home_pose: home
