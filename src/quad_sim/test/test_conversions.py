"""Message boundary: numpy <-> ROS messages keep values, units, frames and conventions."""
import numpy as np
import pytest

from quad_sim import conversions as cv
from quad_sim.camera import Camera, CameraParams, Room


def test_stamps_round_trip():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1000 * 10 ** 9 + 16_666_666):
        t = cv.time_from_ns(ns)
        assert 0 <= t.nanosec < 10 ** 9
        assert cv.ns_from_time(t) == ns


def test_imu_message():
    m = cv.imu_msg((0.1, -0.2, 0.3), (0.0, 0.5, 9.81), 1_500_000_000, 1e-4, 2e-3)
    assert m.header.frame_id == 'base_link' and m.orientation_covariance[0] == -1.0
    assert (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (0.1, -0.2, 0.3)
    assert m.linear_acceleration.z == 9.81
    assert m.angular_velocity_covariance[4] == 1e-4 and m.linear_acceleration_covariance[8] == 2e-3
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 500_000_000)


def test_odometry_round_trip_keeps_xyzw_order():
    q = np.array([0.9, 0.1, -0.2, 0.3])        # core: w, x, y, z
    q /= np.linalg.norm(q)
    m = cv.odometry_msg([1, 2, 3], q, [0.1, 0, 0], [0, 0, 1.0], 5)
    assert m.header.frame_id == 'map' and m.child_frame_id == 'base_link'
    o = m.pose.pose.orientation                 # message: x, y, z, w
    assert (o.x, o.y, o.z, o.w) == pytest.approx((q[1], q[2], q[3], q[0]))
    p, q2, v, w = cv.odometry_to_numpy(m)
    assert np.allclose(p, [1, 2, 3]) and np.allclose(q2, q) and np.allclose(w, [0, 0, 1])


def test_image_and_camera_info():
    img = np.arange(480 * 640, dtype=np.uint32).reshape(480, 640).astype(np.uint8)
    m = cv.image_msg(img, 42)
    assert (m.encoding, m.width, m.height, m.step, m.header.frame_id) == (
        'mono8', 640, 480, 640, 'camera_optical')
    assert np.array_equal(cv.image_to_numpy(m), img)
    with pytest.raises(ValueError):
        cv.image_msg(img.astype(np.float32), 0)
    cam = Camera(CameraParams(dist=(-0.1, 0.01, 0, 0, 0), noise_std=0.0),
                 Room(px_per_m=16.0))
    info = cv.camera_info_msg(cam.camera_info(), 42)
    assert info.header.frame_id == 'camera_optical' and info.distortion_model == 'plumb_bob'
    assert list(info.d) == [-0.1, 0.01, 0, 0, 0]
    assert np.allclose(np.array(info.k).reshape(3, 3), cam.p.K)
    assert np.allclose(np.array(info.p).reshape(3, 4)[:, :3], cam.p.K)


def test_motor_command_and_rc():
    m = cv.motor_command_msg([1100, 1200, 1300, 1400], 123, armed=True)
    ns, pwm, armed = cv.motor_command_from_msg(m)
    assert ns == 123 and armed and list(pwm) == [1100, 1200, 1300, 1400]
    rc = cv.rc_msg([1500, 1500, 1000, 1500, 1900, 1000], 7)
    assert list(rc.channels_us) == [1500, 1500, 1000, 1500, 1900, 1000] and rc.rssi == 255
    assert cv.mag_msg((1e-5, 2e-5, -4e-5), 1).magnetic_field.z == -4e-5
    assert cv.baro_msg(101000.0, 1).fluid_pressure == 101000.0
    assert cv.clock_msg(2_000_000_001).clock.nanosec == 1
