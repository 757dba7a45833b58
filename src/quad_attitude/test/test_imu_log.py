"""IMU log format and importers (csv, npz, EuRoC folder, rosbag2)."""
import pathlib

import numpy as np
import pytest

from quad_attitude import dcm, imu_log
from quad_common import rotations as rot

EUROC = pathlib.Path(__file__).resolve().parents[3] / '..' / 'shared' / 'data' / \
    'euroc_v101_micro'


def _log(n=50, mag=True, truth=True):
    rng = np.random.default_rng(2)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return imu_log.ImuLog('x', np.arange(n) * 0.005 + 10.0, rng.normal(size=(n, 3)),
                          rng.normal(size=(n, 3)) + [0, 0, 9.8],
                          rng.normal(size=(n, 3)) if mag else None, q if truth else None)


@pytest.mark.parametrize('suffix', ['.csv', '.npz'])
@pytest.mark.parametrize('mag,truth', [(True, True), (False, False)])
def test_file_round_trip(tmp_path, suffix, mag, truth):
    log = _log(mag=mag, truth=truth)
    path = tmp_path / f'log{suffix}'
    imu_log.write_file(log, path)
    back = imu_log.read(path)
    for k in ('t', 'gyro', 'accel', 'mag', 'q_true'):
        a, b = getattr(log, k), getattr(back, k)
        assert (a is None) == (b is None), k
        if a is not None:
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)


def test_slerp_and_rotations():
    q0 = dcm.quat_from_matrix(dcm.matrix_from_euler(0.1, 0.2, 0.3))
    q1 = dcm.quat_from_matrix(dcm.matrix_from_euler(0.1, 0.2, 0.5))
    q = imu_log.slerp(np.array([0.0, 1.0]), np.array([q0, q1]), np.array([0.0, 0.5, 1.0]))
    yaws = [dcm.euler_zyx(r)[2] for r in imu_log.quat_to_rot(q)]
    np.testing.assert_allclose(yaws, [0.3, 0.4, 0.5], atol=1e-9)
    np.testing.assert_allclose(imu_log.quat_to_rot(q)[0], dcm.matrix_from_quat(q0), atol=1e-12)
    assert abs(np.linalg.det(imu_log.R_FLU_IMU) - 1.0) < 1e-12


def test_rosbag2_import(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    Imu, Odom = ts.types['sensor_msgs/msg/Imu'], ts.types['nav_msgs/msg/Odometry']
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    V3, Q = ts.types['geometry_msgs/msg/Vector3'], ts.types['geometry_msgs/msg/Quaternion']
    Pose = ts.types['geometry_msgs/msg/Pose']
    PwC, TwC = ts.types['geometry_msgs/msg/PoseWithCovariance'], \
        ts.types['geometry_msgs/msg/TwistWithCovariance']
    Twist, Point = ts.types['geometry_msgs/msg/Twist'], ts.types['geometry_msgs/msg/Point']
    log = _log(mag=False)
    path = tmp_path / 'bag'
    with Writer(path, version=8) as w:
        ci = w.add_connection('/imu/data_raw', Imu.__msgtype__, typestore=ts)
        cg = w.add_connection('/sim/ground_truth', Odom.__msgtype__, typestore=ts)
        for k, t in enumerate(log.t):
            hdr = Header(stamp=Time(sec=int(t), nanosec=int(round((t % 1) * 1e9))),
                         frame_id='base_link')
            z9 = np.zeros(9)
            m = Imu(header=hdr, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=z9 - 1, angular_velocity=V3(*log.gyro[k]),
                    angular_velocity_covariance=z9, linear_acceleration=V3(*log.accel[k]),
                    linear_acceleration_covariance=z9)
            w.write(ci, int(t * 1e9), ts.serialize_cdr(m, Imu.__msgtype__))
            o = Odom(header=hdr, child_frame_id='base_link',
                     pose=PwC(pose=Pose(position=Point(x=0.0, y=0.0, z=0.0),
                                        orientation=Q(*log.q_true[k])), covariance=np.zeros(36)),
                     twist=TwC(twist=Twist(linear=V3(0.0, 0.0, 0.0), angular=V3(0.0, 0.0, 0.0)),
                               covariance=np.zeros(36)))
            w.write(cg, int(t * 1e9), ts.serialize_cdr(o, Odom.__msgtype__))
    back = imu_log.read(path)
    np.testing.assert_allclose(back.t, log.t, atol=2e-9)
    np.testing.assert_allclose(back.gyro, log.gyro)
    np.testing.assert_allclose(back.accel, log.accel)
    assert back.mag is None
    d = np.abs(np.sum(back.q_true * log.q_true, axis=1))     # same rotation (sign free)
    np.testing.assert_allclose(d, 1.0, atol=1e-6)


@pytest.mark.skipif(not (EUROC / 'mav0').is_dir(), reason='no ../shared/data/euroc_v101_micro')
def test_euroc_import_frames():
    log = imu_log.read(EUROC)
    assert len(log.t) == 29120 and log.mag is None
    a0 = log.accel[:200].mean(axis=0)
    up = imu_log.quat_to_rot(log.q_true[:200])[:, 2, :].mean(axis=0)
    # at rest the accelerometer's up (FLU) agrees with the truth's up within 1 deg
    c = a0 @ up / np.linalg.norm(a0) / np.linalg.norm(up)
    assert np.degrees(np.arccos(min(1.0, c))) < 1.0
    assert a0[2] > 8.5


def test_from_ned_frd_frames():
    """A body heading 30 deg east of north, 10 deg nose up, 5 deg right wing down (NED/FRD,
    aerospace ZYX): in ENU/FLU yaw 60 deg (from east), pitch -10 deg (FLU: nose down is +),
    roll 5 deg; its still accelerometer is the world up, its magnetometer points north."""
    g, bh, bz = 9.81, 2.0e-5, 4.0e-5
    r = rot.euler_to_rotation(*np.radians([5.0, 10.0, 30.0]))      # NED <- FRD, ZYX
    f_frd = r.T @ [0.0, 0.0, -g]                 # specific force: minus gravity (NED +z)
    m_frd = r.T @ [bh, 0.0, bz]                  # north and down
    yaw_rate_frd = [0.0, 0.0, 0.5]               # about down: turning right (clockwise)
    log = imu_log.from_ned_frd('t', [0.0], [yaw_rate_frd], [f_frd], [m_frd], [r])
    r_enu = imu_log.quat_to_rot(log.q_true)[0]
    assert np.allclose(np.degrees(rot.rotation_to_euler(r_enu)), [5.0, -10.0, 60.0])
    assert np.allclose(log.accel[0], r_enu.T @ [0.0, 0.0, g])       # up in body
    assert np.allclose(log.mag[0], r_enu.T @ [0.0, bh, -bz])         # north (+y), down (-z)
    assert np.allclose(log.gyro[0], [0.0, 0.0, -0.5])                # FLU: clockwise is -z
