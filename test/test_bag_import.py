"""bag_import on the shared EuRoC V1_01 micro folder: the bag read back against the raw files."""
import pathlib

import cv2
from harness import RosGraph
from mcap.reader import make_reader
import numpy as np
import pytest
from quad_vslam import quaternion as quat
from quad_vslam import slam
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from scipy.spatial.transform import Rotation
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT.parent / 'shared' / 'data' / 'euroc_v101_micro'
MAV0 = DATA / 'mav0'
DURATION = 5.0          # [s] of the 145 s IMU/truth; covers all 95 frames (4.75 s)
R_FLU_IMU = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], float)

pytestmark = pytest.mark.skipif(not (MAV0 / 'imu0' / 'data.csv').is_file(),
                                reason=f'EuRoC micro data not found at {DATA}')

TYPES = {'/imu/data_raw': 'sensor_msgs/msg/Imu', '/camera/image_raw': 'sensor_msgs/msg/Image',
         '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
         '/sim/ground_truth': 'nav_msgs/msg/Odometry'}


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def raw_files():
    """(image ns, IMU ns, IMU rows, truth ns) straight from the dataset files."""
    imu = np.loadtxt(MAV0 / 'imu0' / 'data.csv', delimiter=',', comments='#',
                     dtype=np.float64)
    imu_ns = np.array([int(ln.split(',')[0]) for ln in
                       (MAV0 / 'imu0' / 'data.csv').read_text().splitlines()
                       if ln and not ln.startswith('#')], np.int64)
    img_ns = np.array(sorted(int(f.stem) for f in (MAV0 / 'cam0' / 'data').glob('*.png')),
                      np.int64)
    (gt_file,) = (MAV0 / 'state_groundtruth_estimate0').glob('*.txt')
    gt_ns = []
    for ln in gt_file.read_text().splitlines():
        if ln.strip() and not ln.startswith('#'):
            sec, frac = ln.split()[0].split('.')
            gt_ns.append(int(sec) * 1_000_000_000 + int(frac.ljust(9, '0')))
    return img_ns, imu_ns, imu, np.array(gt_ns, np.int64)


def test_import_euroc_folder(tmp_path):
    bag = tmp_path / 'v101'
    with RosGraph(tmp_path) as g:
        res = g.run('quad_sim', 'bag_import', DATA, '-o', bag, '--duration', DURATION,
                    '--quiet', timeout=120)
        assert res.returncode == 0, res.stderr
        assert 'up = +z: ok' in res.stdout and 'forward = +x: ok' in res.stdout, res.stdout

        # a bad folder: one line naming it, no traceback, non-zero exit
        bad = g.run('quad_sim', 'bag_import', tmp_path, '-o', tmp_path / 'nobag')
        assert bad.returncode != 0
        lines = bad.stderr.strip().splitlines()
        assert len(lines) == 1 and str(tmp_path) in lines[0] and 'Traceback' not in bad.stderr
        assert not (tmp_path / 'nobag').exists()

    img_ns, imu_ns, imu, gt_ns = raw_files()
    t0 = min(img_ns[0], imu_ns[0], gt_ns[0])
    hi = t0 + int(DURATION * 1e9)
    want = {'/camera/image_raw': img_ns[img_ns <= hi], '/camera/camera_info': img_ns[img_ns <= hi],
            '/imu/data_raw': imu_ns[imu_ns <= hi], '/sim/ground_truth': gt_ns[gt_ns <= hi]}
    assert len(want['/camera/image_raw']) == 95

    got = {t: [] for t in TYPES}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert {c.topic: c.msgtype for c in r.connections} == TYPES
        for conn, ts, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            assert ts == stamp_ns(msg), conn.topic          # bag time = header stamp
            got[conn.topic].append(msg)
    for topic, stamps in want.items():
        assert [stamp_ns(m) for m in got[topic]] == list(stamps), topic

    # images: the PNG pixels, mono8, camera_optical; infos: plumb_bob from sensor.yaml
    cal = yaml.safe_load('\n'.join(ln for ln in (MAV0 / 'cam0' / 'sensor.yaml').read_text()
                                   .splitlines() if not ln.startswith('%')))
    fu, fv, cu, cv = cal['intrinsics']
    for k in (0, 47, 94):
        m = got['/camera/image_raw'][k]
        png = cv2.imread(str(MAV0 / 'cam0' / 'data' / f'{img_ns[k]}.png'), cv2.IMREAD_UNCHANGED)
        assert (m.encoding, m.width, m.height, m.header.frame_id) == \
            ('mono8', 752, 480, 'camera_optical')
        np.testing.assert_array_equal(np.asarray(m.data).reshape(480, 752), png)
    info = got['/camera/camera_info'][0]
    assert (info.distortion_model, info.width, info.height) == ('plumb_bob', 752, 480)
    np.testing.assert_allclose(info.d, list(cal['distortion_coefficients']) + [0.0])
    np.testing.assert_allclose(info.k, [fu, 0, cu, 0, fv, cv, 0, 0, 1])
    np.testing.assert_allclose(info.p, [fu, 0, cu, 0, 0, fv, cv, 0, 0, 0, 1, 0])

    # IMU in FLU: the raw rows rotated; gravity up (+z) while the vehicle hovers
    n = len(got['/imu/data_raw'])
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in got['/imu/data_raw']])
    gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                     for m in got['/imu/data_raw']])
    np.testing.assert_allclose(acc, imu[:n, 4:7] @ R_FLU_IMU.T)
    np.testing.assert_allclose(gyro, imu[:n, 1:4] @ R_FLU_IMU.T)
    assert all(m.orientation_covariance[0] == -1.0 and m.header.frame_id == 'base_link'
               for m in got['/imu/data_raw'][:10])
    g = acc[:200].mean(axis=0)
    assert 9.0 < g[2] < 10.0 and g[2] / np.linalg.norm(g) > 0.9, g

    # truth: base_link in map; the gravity it predicts in FLU matches the accelerometer
    odo = got['/sim/ground_truth']
    assert (odo[0].header.frame_id, odo[0].child_frame_id) == ('map', 'base_link')
    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                   m.pose.pose.orientation.z, m.pose.pose.orientation.w] for m in odo])
    g_truth = Rotation.from_quat(q[:20]).inv().apply([0, 0, 9.81]).mean(axis=0)
    np.testing.assert_allclose(g_truth, g, atol=0.3)

    # the replay parameters: vslam_node's mount applied as vslam_node applies it gives
    # R_flu_cam = R_flu_imu R_imu_cam, with the camera looking forward
    params = yaml.safe_load((tmp_path / 'v101_replay.yaml').read_text())
    rpy = params['/vslam_node']['ros__parameters']['camera_mount_rpy_deg']
    q_bc = quat.mul(quat.from_euler_rpy(*np.radians(rpy)), slam.Q_BODY_CAM_FORWARD)
    R_fc = R_FLU_IMU @ np.array(cal['T_BS']['data']).reshape(4, 4)[:3, :3]
    np.testing.assert_allclose(quat.to_rotation(q_bc), R_fc, atol=1e-5)
    assert R_fc[0, 2] > 0.99 and R_fc[1, 0] < -0.99 and R_fc[2, 1] < -0.99

    # independently readable as MCAP (the default storage)
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as f:
        summary = make_reader(f).get_summary()
    counts = {summary.channels[c].topic: k
              for c, k in summary.statistics.channel_message_counts.items()}
    assert counts == {t: len(s) for t, s in want.items()}
