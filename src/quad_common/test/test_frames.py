"""quad_common.frames: hand-checked frame changes ENU/FLU <-> NED/FRD and the '+' motor map."""
import math

import numpy as np
import pytest
from quad_common import contract, frames
from quad_common import rotations as rot


def test_vectors_hand_checked():
    # North 1, east 2, down 3  ->  east 2, north 1, up -3.
    np.testing.assert_allclose(frames.ned_to_enu([1, 2, 3]), [2, 1, -3])
    np.testing.assert_allclose(frames.enu_to_ned([2, 1, -3]), [1, 2, 3])
    # Forward 1, right 2, down 3  ->  forward 1, left -2, up -3.
    np.testing.assert_allclose(frames.frd_to_flu([1, 2, 3]), [1, -2, -3])
    np.testing.assert_allclose(frames.flu_to_frd([1, -2, -3]), [1, 2, 3])


def test_frame_change_matrices_are_rotations_and_match_the_quaternions():
    for r in (frames.R_ENU_NED, frames.R_FLU_FRD):
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(rot.to_rotation(frames.Q_ENU_NED), frames.R_ENU_NED, atol=1e-12)
    np.testing.assert_allclose(rot.to_rotation(frames.Q_FRD_FLU), frames.R_FLU_FRD, atol=1e-12)


def test_attitude_change_is_the_matrix_product_and_its_own_inverse():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rot.normalize(rng.standard_normal(4))
        q_ned = frames.q_enu_flu_to_ned_frd(q)
        np.testing.assert_allclose(
            rot.to_rotation(q_ned), frames.R_ENU_NED @ rot.to_rotation(q) @ frames.R_FLU_FRD,
            atol=1e-12)
        back = frames.q_ned_frd_to_enu_flu(q_ned)
        assert rot.angle_between(back, q) < 1e-12


def test_nose_north_level_is_yaw_90_enu():
    q = frames.q_ned_frd_to_enu_flu(rot.IDENTITY)
    np.testing.assert_allclose(rot.to_euler_rpy(q), [0.0, 0.0, math.pi / 2], atol=1e-12)


def test_plus_motor_map():
    servo = [1100, 1200, 1300, 1400]     # ArduCopter motors 1 right, 2 left, 3 front, 4 back
    rotors = frames.servo_to_rotors(servo)
    assert rotors[contract.ROTOR_FRONT] == 1300 and rotors[contract.ROTOR_RIGHT] == 1100
    assert rotors[contract.ROTOR_REAR] == 1400 and rotors[contract.ROTOR_LEFT] == 1200
