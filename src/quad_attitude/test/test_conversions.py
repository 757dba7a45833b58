"""Message <-> core conversions (messages x, y, z, w; cores w-first; frames unchanged)."""
import math

from geometry_msgs.msg import Quaternion
import numpy as np
import pytest
from quad_attitude import conversions as cv
from quad_attitude import dcm
from quad_common import rotations
from quad_common.node import stamp_to_s
from sensor_msgs.msg import Imu


def _q(x, y, z, w):
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def test_quaternion_order_and_euler():
    r = rotations.euler_to_rotation(0.1, -0.2, 2.0)
    q = cv.to_quaternion(rotations.from_rotation(r))
    assert q.w > 0
    np.testing.assert_allclose(cv.quat_to_euler(q), (0.1, -0.2, 2.0), atol=1e-12)
    np.testing.assert_allclose(rotations.to_rotation(cv.quat_wxyz(q)), r, atol=1e-12)
    # 90 deg yaw: z and w carry it (x, y, z, w order)
    q = cv.to_quaternion(rotations.from_euler_rpy(0, 0, math.pi / 2))
    assert (q.x, q.y) == pytest.approx((0, 0)) and q.z == pytest.approx(q.w)
    # non-unit quaternions are normalised, garbage rejected
    np.testing.assert_allclose(cv.quat_to_euler(_q(0, 0, 2 * math.sin(0.25),
                                                   2 * math.cos(0.25))), (0, 0, 0.5), atol=1e-12)
    for bad in [(0, 0, 0, 0), (math.nan, 0, 0, 1)]:
        with pytest.raises(ValueError):
            cv.quat_to_euler(_q(*bad))


def test_imu_estimate_message():
    src = Imu()
    src.header.stamp.sec, src.header.stamp.nanosec = 12, 500000000
    src.header.frame_id = 'base_link'
    src.linear_acceleration.z = 9.8
    src.angular_velocity_covariance[0] = 1e-6
    st = dcm.initial_state((0.0, 1.0, 9.7), None)._replace(omega=(0.1, 0.2, 0.3))
    out = cv.imu_estimate_msg(src, st, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-3])
    assert stamp_to_s(out.header.stamp) == 12.5 and out.header.frame_id == 'base_link'
    assert (out.angular_velocity.x, out.angular_velocity.z) == (0.1, 0.3)
    assert out.linear_acceleration.z == 9.8 and out.angular_velocity_covariance[0] == 1e-6
    assert out.orientation_covariance[8] == 1e-3
    roll, pitch, _ = cv.quat_to_euler(out.orientation)
    assert roll == pytest.approx(math.atan2(1.0, 9.7)) and pitch == pytest.approx(0.0)


def test_motor_and_status_messages():
    src = Imu()
    src.header.stamp.sec, src.header.stamp.nanosec = 3, 5000000
    m = cv.motor_command_msg(src.header, (1000, 1200, 1300, 1400), True)
    assert list(m.pwm_us) == [1000, 1200, 1300, 1400] and m.armed
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (3, 5000000)
    s = cv.controller_status_msg(src.header.stamp, 1, 0, True, False, True, (0.1, 0.2, 0.3),
                                 (math.nan, 0.0, -0.1))
    assert s.source_requested == 1 and s.source_active == 0 and s.vision_stale
    assert s.reference.z == 0.3 and s.error.x == 0.0 and s.error.z == -0.1


def test_gyro_known_is_false_only_for_the_rep145_marking():
    msg = Imu()
    assert cv.gyro_known(msg)                       # covariance 0: unknown covariance
    msg.angular_velocity_covariance[0] = 1e-6
    assert cv.gyro_known(msg)
    msg.angular_velocity_covariance[0] = -1.0      # REP-145: no angular velocity
    assert not cv.gyro_known(msg)
