"""Conversion tests with hand-checked values (NED/FRD <-> ENU/FLU, quaternions, units)."""
import math
import types

import numpy as np
import pytest
from quad_common import contract
from quad_common import rotations as rot

from quad_mavlink_bridge import conversions as cv

S = math.sqrt(0.5)


def test_level_north_is_yaw_90_in_enu():
    # Nose north, level: FRD aligned with NED. In ENU, base_link x points north = +y_ENU,
    # i.e. a yaw of +90 deg about z up: q = (0, 0, sin 45, cos 45) in x, y, z, w.
    q = cv.attitude_euler_to_enu_flu(0.0, 0.0, 0.0)
    np.testing.assert_allclose(q, [0, 0, S, S], atol=1e-12)


def test_level_east_is_identity_in_enu():
    # Nose east (NED yaw +90 deg): base_link aligned with ENU.
    q = cv.attitude_euler_to_enu_flu(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(q, [0, 0, 0, 1], atol=1e-12)


def test_roll_right_and_pitch_up_hand_checked():
    # Nose east, roll right wing down by 30 deg (NED roll +30). In FLU/ENU this is a
    # rotation about x by +30 deg (right wing down = left wing up = positive FLU roll, since
    # FLU x is the same forward axis and y, z both flip): q = (sin 15, 0, 0, cos 15).
    a = math.radians(30)
    q = cv.attitude_euler_to_enu_flu(a, 0.0, math.pi / 2)
    np.testing.assert_allclose(q, [math.sin(a / 2), 0, 0, math.cos(a / 2)], atol=1e-12)
    # Nose east, pitch up 20 deg (NED pitch +20): the nose rises; about FLU y (left) a nose-up
    # rotation is negative: q = (0, -sin 10, 0, cos 10).
    b = math.radians(20)
    q = cv.attitude_euler_to_enu_flu(0.0, b, math.pi / 2)
    np.testing.assert_allclose(q, [0, -math.sin(b / 2), 0, math.cos(b / 2)], atol=1e-12)


def test_quaternion_rotates_vectors_consistently():
    rng = np.random.default_rng(3)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-1.4, 1.4, 3)
        q_ned = rot.from_euler_rpy(roll, pitch, yaw)
        q_enu = cv.quat_ned_frd_to_enu_flu(q_ned)
        v_frd = rng.normal(size=3)
        # World vector computed both ways must agree.
        w_ned = rot.to_rotation(q_ned) @ v_frd
        w_enu = rot.to_rotation(rot.from_xyzw(q_enu)) @ cv.frd_to_flu(v_frd)
        np.testing.assert_allclose(w_enu, cv.ned_to_enu(w_ned), atol=1e-12)
        # Round trip back to Euler.
        r2 = cv.enu_flu_to_attitude_euler(q_enu)
        np.testing.assert_allclose(r2, [roll, pitch, yaw], atol=1e-9)


def test_euler_matches_zyx_matrix():
    # ATTITUDE's Euler set is the one of quad_common.rotations: R = Rz(yaw) Ry(pitch) Rx(roll).
    roll, pitch, yaw = 0.3, -0.4, 2.0
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(rot.to_rotation(rot.from_euler_rpy(roll, pitch, yaw)),
                               rz @ ry @ rx, atol=1e-12)


def test_bad_quaternion_raises():
    with pytest.raises(ValueError):
        cv.quat_enu_flu_to_ned_frd([0, 0, 0, 0])
    with pytest.raises(ValueError):
        cv.quat_enu_flu_to_ned_frd([float('nan'), 0, 0, 1])


def test_imu_units_hand_checked():
    # Level and still: FRD specific force (0, 0, -1000 mG) -> FLU (0, 0, +9.80665 m/s^2).
    acc, gyro, mag = cv.imu_scaled_to_flu((100, -50, -1000), (10, -20, 30), (200, -100, 400))
    np.testing.assert_allclose(acc, [0.980665, 0.4903325, 9.80665], rtol=1e-12)
    np.testing.assert_allclose(gyro, [0.010, 0.020, -0.030], rtol=1e-12)
    # 1 mgauss = 1e-7 T.
    np.testing.assert_allclose(mag, [2e-5, 1e-5, -4e-5], rtol=1e-12)
    assert cv.hpa_to_pa(1013.25) == pytest.approx(101325.0)


def test_servo_to_rotor_arducopter_plus():
    # ArduCopter '+': motor 1 right, 2 left, 3 front, 4 back.
    # Contract: rotor 1 front, 2 right, 3 rear, 4 left.
    assert cv.servo_to_rotors([1100, 1200, 1300, 1400, 0, 0, 0, 0]) == [1300, 1100, 1400, 1200]
    rotors = cv.servo_to_rotors([1100, 1200, 1300, 1400])
    assert rotors[contract.ROTOR_FRONT] == 1300 and rotors[contract.ROTOR_LEFT] == 1200


def test_rc_lists():
    raw = [1500, 1600, 1100, 1400, 65535, 1000] + [65535] * 12
    assert cv.rc_channels_list(raw, 6) == [1500, 1600, 1100, 1400, 0, 1000]
    # channel n of RC_CHANNELS is contract index n - 1 (throttle = channel 3)
    assert cv.rc_channels_list(raw, 6)[contract.RC_THROTTLE] == 1100
    vals = cv.rc_override_values([1500, 0, 1200])
    assert vals[:3] == [1500, 65535, 1200]
    assert vals[3:] == [65535] * 15 and len(vals) == 18


def test_pose_to_vision_hand_checked():
    # base_link at ENU (east 1, north 2, up 3), nose east level (identity in ENU):
    # NED position (2, 1, -3); NED yaw +90 deg, roll = pitch = 0.
    pos, rpy, q, cov = cv.pose_to_vision((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(pos, [2, 1, -3])
    np.testing.assert_allclose(rpy, [0, 0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(q, [S, 0, 0, S], atol=1e-12)
    assert math.isnan(cov[0]) and len(cov) == 21


def test_pose_covariance_transform():
    c = np.diag([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    c[0, 1] = c[1, 0] = 0.5  # x-y (east-north) correlation
    c[3, 4] = c[4, 3] = 0.05  # roll-pitch correlation
    out = cv.pose_cov_enu_flu_to_ned_frd(c)
    # North variance = ENU y variance, east = ENU x, down = up.
    np.testing.assert_allclose(np.diag(out), [2, 1, 3, 0.1, 0.2, 0.3])
    assert out[0, 1] == pytest.approx(0.5)  # north-east correlation is unchanged
    assert out[3, 4] == pytest.approx(-0.05)  # roll (x) kept, pitch axis flipped
    tri = cv.cov_upper_triangle(out)
    assert len(tri) == 21
    assert tri[0] == 2 and tri[1] == pytest.approx(0.5) and tri[6] == 1  # (0,0) (0,1) (1,1)
    assert tri[20] == pytest.approx(0.3)


def test_attitude_and_pressure_checks():
    q, rate = cv.attitude_to_enu_flu(0.0, 0.0, math.pi / 2, (0.01, -0.02, 0.03))
    np.testing.assert_allclose(q, [0, 0, 0, 1], atol=1e-12)  # nose east, level
    np.testing.assert_allclose(rate, [0.01, 0.02, -0.03])  # FRD -> FLU
    with pytest.raises(ValueError):
        cv.attitude_to_enu_flu(float('nan'), 0.0, 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        cv.attitude_to_enu_flu(0.0, 0.0, 0.0, (0.0, float('inf'), 0.0))
    assert cv.pressure_to_pa(1013.25) == pytest.approx(101325.0)
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(ValueError):
            cv.pressure_to_pa(bad)


def test_statustext_severity_to_log_level():
    levels = [cv.statustext_log(sev, b'x')[0] for sev in range(8)]
    # EMERGENCY, ALERT, CRITICAL, ERROR, WARNING, NOTICE, INFO, DEBUG
    assert levels == ['fatal', 'fatal', 'error', 'error', 'warn', 'info', 'info', 'debug']
    assert cv.statustext_log(4, b'PreArm: check\x00\x00') == ('warn', 'autopilot: PreArm: check')
    assert cv.statustext_log(6, 'text')[1] == 'autopilot: text'


def test_link_status_counters_wrap_to_uint32():
    st = types.SimpleNamespace(
        connected=True, system_id=1, component_id=1, autopilot=3, vehicle_type=2, armed=False,
        mode='STABILIZE', received=2**32 + 5, lost=1, undecodable=2, foreign=3, unknown=4,
        rejected_signature=5, reboots=6, signing_enabled=True, ground_undecodable=2**32 + 7,
        seconds_since_heartbeat=lambda now: now - 10.0)
    msg = cv.fill_link_status(types.SimpleNamespace(header=types.SimpleNamespace()), 'stamp',
                              st, 12.5)
    assert msg.header.stamp == 'stamp' and msg.connected and msg.mode == 'STABILIZE'
    assert msg.packets_received == 5 and msg.reboots == 6
    assert msg.ground_packets_undecodable == 7
    assert msg.seconds_since_heartbeat == 2.5
