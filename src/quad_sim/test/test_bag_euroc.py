"""bag_import's pure core: EuRoC/ASL reading, the IMU -> FLU rotation, truth, camera mount."""
import pathlib

import cv2
import numpy as np
import pytest
from quad_common.rotations import from_xyzw, to_xyzw
from quad_sim.bag import euroc, importer
from quad_sim.bag.common import make_typestore
from quad_sim.camera import CameraParams
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation
import yaml

R = euroc.R_FLU_IMU_EUROC
T0 = 1403715273262142976            # a EuRoC-like ns stamp


def wxyz(r):
    """w-first quaternions (N, 4) of a scipy Rotation (scipy is x, y, z, w)."""
    return np.array([from_xyzw(q) for q in np.reshape(r.as_quat(), (-1, 4))])


def scipy_rot(q_wxyz):
    return Rotation.from_quat(to_xyzw(q_wxyz))


def test_euroc_preset_is_a_rotation_with_imu_x_up_and_z_forward():
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, 1])     # IMU +x = up
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0])     # IMU +z = forward
    np.testing.assert_allclose(R @ [0, 1, 0], [0, -1, 0])    # IMU +y = right


def test_accel_at_rest_reads_up_in_flu():
    # At rest, level: specific force +g along the IMU's up axis (+x on EuRoC's VI-Sensor).
    accel_imu = np.array([[9.81, 0.0, 0.0], [9.80, 0.01, -0.02]])
    flu = euroc.rotate_vectors(R, accel_imu)
    np.testing.assert_allclose(flu[0], [0.0, 0.0, 9.81])
    assert flu[1][2] == pytest.approx(9.80)
    # gyro about the IMU's up axis = yaw rate about FLU +z
    np.testing.assert_allclose(euroc.rotate_vectors(R, [[0.1, 0.0, 0.0]])[0], [0, 0, 0.1])


def _t_bs(rpy_deg):
    """A T_BS (camera -> IMU) of a camera mounted forward, then rotated by rpy_deg in FLU."""
    T = np.eye(4)
    T[:3, :3] = R.T @ euroc.mount_rotation(rpy_deg)
    T[:3, 3] = [0.01, -0.06, 0.02]
    return T


def test_camera_mount_forward_and_rpy_convention():
    rpy = (-0.85, -0.24, -1.47)
    R_fc, got, xyz = euroc.camera_mount(R, _t_bs(rpy))
    np.testing.assert_allclose(got, rpy, atol=1e-9)
    # optical z (forward) ~ +x_flu, optical x (right) ~ -y_flu, optical y (down) ~ -z_flu
    assert R_fc[:, 2] @ [1, 0, 0] > 0.999
    assert R_fc[:, 0] @ [0, -1, 0] > 0.999
    assert R_fc[:, 1] @ [0, 0, -1] > 0.999
    np.testing.assert_allclose(xyz, R @ [0.01, -0.06, 0.02])
    # the same convention as sim_node's camera (and vslam_node's camera_mount_rpy_deg)
    np.testing.assert_allclose(CameraParams(mount_rpy_deg=tuple(got)).R_bc, R_fc, atol=1e-12)
    # an ideal forward mount is rpy 0
    _, zero, _ = euroc.camera_mount(R, _t_bs((0, 0, 0)))
    np.testing.assert_allclose(zero, 0.0, atol=1e-12)


def test_truth_attitude_becomes_base_link_in_map_xyzw():
    # base_link level, yaw 30 deg in map; the IMU is base_link rotated by R_flu_imu^T
    R_map_base = Rotation.from_euler('z', 30, degrees=True).as_matrix()
    q_world_imu = wxyz(Rotation.from_matrix(R_map_base @ R))
    q = euroc.truth_to_base(q_world_imu, R)[0]
    s, c = np.sin(np.radians(15)), np.cos(np.radians(15))
    np.testing.assert_allclose(q, [c, 0.0, 0.0, s], atol=1e-12)     # w, x, y, z
    # gravity predicted by the converted truth = FLU accel at rest (the IMU's own reading)
    accel_imu = scipy_rot(q_world_imu[0]).inv().apply([0, 0, 9.81])
    np.testing.assert_allclose(scipy_rot(q).inv().apply([0, 0, 9.81]),
                               euroc.rotate_vectors(R, accel_imu[None])[0], atol=1e-12)


def test_body_twist_from_finite_differences():
    ns = T0 + 50_000_000 * np.arange(40, dtype=np.int64)
    t = (ns - T0) * 1e-9
    yaw = 0.5 * t                       # 0.5 rad/s about z
    q = wxyz(Rotation.from_euler('z', yaw[:, None]))
    p = np.column_stack([np.cos(yaw), np.sin(yaw), 0.2 * t])   # circle of radius 1
    v, w = euroc.body_twist(ns, p, q)
    np.testing.assert_allclose(w, np.tile([0, 0, 0.5], (len(t), 1)), atol=1e-9)
    # in the body frame: tangential 0.5 m/s along body y, climb 0.2 m/s
    np.testing.assert_allclose(v[1:-1], np.tile([0, 0.5, 0.2], (len(t) - 2, 1)), atol=2e-4)
    assert euroc.body_twist(ns[:1], p[:1], q[:1])[0].shape == (1, 3)


def test_parse_rotation():
    np.testing.assert_array_equal(euroc.parse_rotation('euroc'), R)
    np.testing.assert_array_equal(euroc.parse_rotation('identity'), np.eye(3))
    np.testing.assert_array_equal(euroc.parse_rotation('0,0,1, 0,-1,0, 1,0,0'), R)
    for bad in ('nope', '1 2 3', '1 0 0 0 1 0 0 0 -1', '2 0 0 0 1 0 0 0 1'):
        with pytest.raises(euroc.DatasetError):
            euroc.parse_rotation(bad)


def test_window():
    lo, hi = euroc.window(T0, 1.5, 2.0)
    assert (lo, hi) == (T0 + 1_500_000_000, T0 + 3_500_000_000)
    assert euroc.window(T0)[1] is None
    m = euroc.in_window([T0, T0 + 1_500_000_000, T0 + 3_500_000_001], lo, hi)
    assert list(m) == [False, True, False]


# -- a small synthetic ASL folder ----------------------------------------------------------
def make_dataset(root, n_img=3, n_imu=40, truth='tum'):
    mav0 = pathlib.Path(root) / 'mav0'
    (mav0 / 'cam0' / 'data').mkdir(parents=True)
    (mav0 / 'imu0').mkdir()
    (mav0 / euroc.TRUTH_DIR).mkdir()
    t_bs = _t_bs((1.0, -2.0, 3.0))
    (mav0 / 'cam0' / 'sensor.yaml').write_text(
        '%YAML:1.0\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data: ['
        + ', '.join(f'{v:.12f}' for v in t_bs.ravel()) + ']\nrate_hz: 20\n'
        'resolution: [16, 12]\ncamera_model: pinhole\nintrinsics: [450.5, 451.5, 8.1, 6.2]\n'
        'distortion_model: radial-tangential\n'
        'distortion_coefficients: [-0.28, 0.07, 0.0002, 0.00002]\n')
    rng = np.random.default_rng(3)
    imgs = []
    rows = ['#timestamp [ns],filename']
    for k in range(n_img):
        ns = T0 + k * 50_000_000
        img = rng.integers(0, 256, (12, 16), dtype=np.uint8)
        cv2.imwrite(str(mav0 / 'cam0' / 'data' / f'{ns}.png'), img)
        imgs.append((ns, img))
        rows.append(f'{ns},{ns}.png')
    (mav0 / 'cam0' / 'data.csv').write_text('\n'.join(rows) + '\n')
    lines = ['#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z']
    for k in range(n_imu):
        lines.append(f'{T0 + k * 5_000_000},0.01,0.02,{0.001 * k},9.81,0.1,-0.2')
    (mav0 / 'imu0' / 'data.csv').write_text('\n'.join(lines) + '\n')
    q_wi = Rotation.from_matrix(Rotation.from_euler('z', 30, degrees=True).as_matrix() @ R)
    qx, qy, qz, qw = q_wi.as_quat()
    if truth == 'tum':
        tl = ['# timestamp(s) tx ty tz qx qy qz qw']
        for k in range(4):
            tl.append(f'1403715273.{262142976 + k * 50_000_000:09d} {k * 0.1} 2.0 1.0 '
                      f'{qx} {qy} {qz} {qw}')
        (mav0 / euroc.TRUTH_DIR / 'gt_tum.txt').write_text('\n'.join(tl) + '\n')
    else:
        tl = ['#timestamp, p_x, p_y, p_z, q_w, q_x, q_y, q_z, v_x, v_y, v_z']
        for k in range(4):
            tl.append(f'{T0 + k * 50_000_000},{k * 0.1},2.0,1.0,{qw},{qx},{qy},{qz},2,0,0')
        (mav0 / euroc.TRUTH_DIR / 'data.csv').write_text('\n'.join(tl) + '\n')
    return mav0, imgs


@pytest.mark.parametrize('fmt', ['tum', 'asl'])
def test_read_truth_formats_exact_ns_and_xyzw(tmp_path, fmt):
    mav0, _ = make_dataset(tmp_path, truth=fmt)
    tr = euroc.read_truth(euroc.default_truth_file(mav0))
    assert tr.fmt == fmt
    assert list(tr.ns) == [T0 + k * 50_000_000 for k in range(4)]   # no float rounding
    q_base = euroc.truth_to_base(tr.q, R)
    s, c = np.sin(np.radians(15)), np.cos(np.radians(15))
    np.testing.assert_allclose(q_base, np.tile([c, 0, 0, s], (4, 1)), atol=1e-9)   # w x y z
    np.testing.assert_allclose(tr.p[:, 0], [0.0, 0.1, 0.2, 0.3])


def read_bag(path):
    out = {}
    with AnyReader([pathlib.Path(path)], default_typestore=make_typestore()) as r:
        for conn, ts, raw in r.messages():
            out.setdefault(conn.topic, []).append((ts, r.deserialize(raw, conn.msgtype),
                                                   conn.msgtype))
    return out


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_import_synthetic_folder(tmp_path, capsys):
    mav0, imgs = make_dataset(tmp_path / 'ds')
    bag = tmp_path / 'bag'
    assert importer.main([str(tmp_path / 'ds'), '-o', str(bag), '--quiet']) == 0
    out = capsys.readouterr().out
    assert 'camera_mount_rpy_deg = [1.0000, -2.0000, 3.0000]' in out
    got = read_bag(bag)
    assert {t: len(v) for t, v in got.items()} == {
        '/imu/data_raw': 40, '/camera/image_raw': 3, '/camera/camera_info': 3,
        '/sim/ground_truth': 4}
    for topic, rows in got.items():
        assert all(ts == stamp_ns(m) for ts, m, _ in rows), topic
    ts, imu, mtype = got['/imu/data_raw'][0]
    assert mtype == 'sensor_msgs/msg/Imu' and imu.header.frame_id == 'base_link'
    assert imu.orientation_covariance[0] == -1.0
    np.testing.assert_allclose([imu.linear_acceleration.x, imu.linear_acceleration.y,
                                imu.linear_acceleration.z], [-0.2, -0.1, 9.81])
    np.testing.assert_allclose([imu.angular_velocity.x, imu.angular_velocity.y,
                                imu.angular_velocity.z], [0.0, -0.02, 0.01])
    frames = zip(got['/camera/image_raw'], imgs, got['/camera/camera_info'])
    for (ts, img, _), (ns, png), (ts2, info, _) in frames:
        assert ts == ns == ts2
        assert (img.encoding, img.width, img.height, img.step) == ('mono8', 16, 12, 16)
        assert img.header.frame_id == info.header.frame_id == 'camera_optical'
        np.testing.assert_array_equal(np.asarray(img.data).reshape(12, 16), png)
        assert info.distortion_model == 'plumb_bob'
        np.testing.assert_allclose(info.d, [-0.28, 0.07, 0.0002, 0.00002, 0.0])
        np.testing.assert_allclose(info.k, [450.5, 0, 8.1, 0, 451.5, 6.2, 0, 0, 1])
        np.testing.assert_allclose(info.p, [450.5, 0, 8.1, 0, 0, 451.5, 6.2, 0, 0, 0, 1, 0])
        np.testing.assert_allclose(info.r, np.eye(3).ravel())
    _, odo, mtype = got['/sim/ground_truth'][1]
    assert mtype == 'nav_msgs/msg/Odometry'
    assert (odo.header.frame_id, odo.child_frame_id) == ('map', 'base_link')
    o = odo.pose.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w],
                               [0, 0, np.sin(np.radians(15)), np.cos(np.radians(15))], atol=1e-9)
    # 0.1 m per 50 ms along map x, base_link yawed 30 deg: body velocity rotated by -30 deg
    v = odo.twist.twist.linear
    np.testing.assert_allclose([v.x, v.y, v.z], [2 * np.cos(np.radians(30)),
                                                 -2 * np.sin(np.radians(30)), 0], atol=1e-6)
    # the parameter file next to the bag
    params = yaml.safe_load((tmp_path / 'bag_replay.yaml').read_text())
    vs = params['/vslam_node']['ros__parameters']
    np.testing.assert_allclose(vs['camera_mount_rpy_deg'], [1.0, -2.0, 3.0], atol=1e-4)
    assert vs['use_sim_time'] is True and vs['align_on_start'] is True
    assert params['/dcm_node']['ros__parameters']['use_sim_time'] is True


def test_import_crop_no_images_sqlite(tmp_path):
    make_dataset(tmp_path / 'ds')
    bag = tmp_path / 'bag'
    assert importer.main([str(tmp_path / 'ds'), '-o', str(bag), '--quiet', '--no-images',
                          '--start', '0.05', '--duration', '0.1', '--storage', 'sqlite3',
                          '--imu-rotation', *'0 0 1 0 -1 0 1 0 0'.split()]) == 0
    got = read_bag(bag)
    assert set(got) == {'/imu/data_raw', '/sim/ground_truth'}
    imu_ns = [stamp_ns(m) for _, m, _ in got['/imu/data_raw']]
    assert imu_ns[0] == T0 + 50_000_000 and imu_ns[-1] == T0 + 150_000_000
    assert len(imu_ns) == 21 and len(got['/sim/ground_truth']) == 3
    a = got['/imu/data_raw'][0][1].linear_acceleration
    np.testing.assert_allclose([a.x, a.y, a.z], [-0.2, -0.1, 9.81])
    assert list(bag.glob('*.db3'))


def _one_line_error(capsys, argv, *needles):
    rc = importer.main([str(a) for a in argv] + ['--quiet'])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc != 0
    assert len(lines) == 1 and 'Traceback' not in err, err
    for n in needles:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


def test_bad_inputs_give_one_line_errors(tmp_path, capsys):
    _one_line_error(capsys, [tmp_path / 'nope', '-o', tmp_path / 'b1'], 'nope', 'no such folder')
    (tmp_path / 'empty').mkdir()
    _one_line_error(capsys, [tmp_path / 'empty', '-o', tmp_path / 'b2'], 'not an EuRoC/ASL')

    mav0, _ = make_dataset(tmp_path / 'trunc')
    csv = mav0 / 'imu0' / 'data.csv'
    text = csv.read_text()
    csv.write_text(text[: len(text) // 2].rsplit(',', 3)[0])      # cut inside a line
    _one_line_error(capsys, [tmp_path / 'trunc', '-o', tmp_path / 'b3'], csv, 'line',
                    'truncated')
    assert not (tmp_path / 'b3').exists()

    mav0, _ = make_dataset(tmp_path / 'noimu')
    (mav0 / 'imu0' / 'data.csv').unlink()
    _one_line_error(capsys, [tmp_path / 'noimu', '-o', tmp_path / 'b4'],
                    mav0 / 'imu0' / 'data.csv', 'missing')

    mav0, _ = make_dataset(tmp_path / 'nopng')
    png = sorted((mav0 / 'cam0' / 'data').glob('*.png'))[1]
    png.unlink()
    _one_line_error(capsys, [tmp_path / 'nopng', '-o', tmp_path / 'b5'], png, 'missing')

    mav0, _ = make_dataset(tmp_path / 'badpng')
    png = sorted((mav0 / 'cam0' / 'data').glob('*.png'))[2]
    png.write_bytes(b'not a png')
    _one_line_error(capsys, [tmp_path / 'badpng', '-o', tmp_path / 'b6'], png, 'unreadable')
    assert not (tmp_path / 'b6').exists()       # no half-written bag left behind

    mav0, _ = make_dataset(tmp_path / 'badtruth')
    _one_line_error(capsys, [tmp_path / 'badtruth', '-o', tmp_path / 'b7', '--truth',
                             tmp_path / 'gt.txt'], tmp_path / 'gt.txt', 'missing')
    (tmp_path / 'gt.txt').write_text('1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0\n')
    _one_line_error(capsys, [tmp_path / 'badtruth', '-o', tmp_path / 'b8', '--truth',
                             tmp_path / 'gt.txt'], tmp_path / 'gt.txt', 'line 2')

    _one_line_error(capsys, [tmp_path / 'badtruth', '-o', tmp_path / 'b9', '--imu-rotation',
                             '1 2 3'], '--imu-rotation')
    (tmp_path / 'exists').mkdir()
    _one_line_error(capsys, [tmp_path / 'badtruth', '-o', tmp_path / 'exists'], 'exists')
