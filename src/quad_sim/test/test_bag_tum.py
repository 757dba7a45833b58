"""bag_import of TUM RGB-D folders: the shared freiburg1_rpy half read back against its text
files, the synthetic gyro, and bad folders (one line naming the file, exit code 2)."""
import pathlib
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
from quad_sim.bag import importer
from quad_sim.bag.common import make_typestore
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation
import yaml

DATA = pathlib.Path(__file__).resolve().parents[3].parent / 'shared' / 'data' \
    / 'tum_fr1_rpy_first_half'
DURATION = 1.5          # [s] from the first frame
FR1_K = [517.306408, 0, 318.643040, 0, 516.469215, 255.313989, 0, 0, 1]
FR1_D = [0.262383, -0.953104, -0.005358, 0.002628, 1.163314]
# camera optical -> base_link of the forward mount: optical z = body x, x = -y, y = -z
R_FORWARD = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
# the Kinect accelerometer's axes in the camera frame: turned 180° about z
R_CAM_ACCEL = np.diag([-1.0, -1.0, 1.0])

need_data = pytest.mark.skipif(not (DATA / 'rgb.txt').is_file(),
                               reason=f'TUM data not found at {DATA}')


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def text_ns(tok):
    sec, frac = tok.split('.')
    return int(sec) * 1_000_000_000 + int(frac.ljust(9, '0'))


def rows(path):
    """(ns, fields) of the data lines of a TUM text file."""
    out = []
    for ln in pathlib.Path(path).read_text().splitlines():
        if ln.strip() and not ln.startswith('#'):
            f = ln.split()
            out.append((text_ns(f[0]), f))
    return out


def read_bag(path):
    out = {}
    with AnyReader([pathlib.Path(path)], default_typestore=make_typestore()) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for conn, ts, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            assert ts == stamp_ns(msg), conn.topic               # bag time = header stamp
            out.setdefault(conn.topic, []).append(msg)
    return types, out


def vec(v):
    return np.array([v.x, v.y, v.z])


def quat_xyzw(o):
    return np.array([o.x, o.y, o.z, o.w])


@pytest.fixture(scope='module')
def plain(tmp_path_factory):
    """The first DURATION s, default options: (bag, stdout, params)."""
    tmp = tmp_path_factory.mktemp('tum')
    bag = tmp / 'half'
    cap = _run(['--duration', DURATION], bag)
    return bag, cap, yaml.safe_load((tmp / 'half_replay.yaml').read_text())


@pytest.fixture(scope='module')
def synthetic(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('tum_gyro')
    bag = tmp / 'gyro'
    cap = _run(['--duration', DURATION, '--synthetic-gyro', '--gyro-seed', '7',
                '--gyro-bias-dps', '2.0', '--mount-rpy', '2 -5 30'], bag)
    return bag, cap, yaml.safe_load((tmp / 'gyro_replay.yaml').read_text())


def _run(extra, bag):
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = importer.main([str(DATA), '-o', str(bag), '--quiet'] + [str(a) for a in extra])
    assert rc == 0, err.getvalue()
    return out.getvalue()


@need_data
def test_topics_counts_stamps_images_and_camera_info(plain):
    bag, out, _ = plain
    assert 'up = +z: ok' in out, out
    types, got = read_bag(bag)
    assert types == {'/imu/data_raw': 'sensor_msgs/msg/Imu',
                     '/camera/image_raw': 'sensor_msgs/msg/Image',
                     '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
                     '/sim/ground_truth': 'nav_msgs/msg/Odometry'}
    frames = rows(DATA / 'rgb.txt')
    lo = frames[0][0]
    hi = lo + int(DURATION * 1e9)
    want_frames = [ns for ns, _ in frames if ns <= hi]
    want_accel = [ns for ns, _ in rows(DATA / 'accelerometer.txt') if lo <= ns <= hi]
    want_truth = [ns for ns, _ in rows(DATA / 'groundtruth.txt') if lo <= ns <= hi]
    assert len(want_frames) == 46
    assert [stamp_ns(m) for m in got['/camera/image_raw']] == want_frames
    assert [stamp_ns(m) for m in got['/camera/camera_info']] == want_frames
    assert [stamp_ns(m) for m in got['/imu/data_raw']] == want_accel
    assert [stamp_ns(m) for m in got['/sim/ground_truth']] == want_truth
    for k in (0, 45):
        m = got['/camera/image_raw'][k]
        assert (m.encoding, m.width, m.height, m.step, m.header.frame_id) == \
            ('mono8', 640, 480, 640, 'camera_optical')
        png = cv2.imread(str(DATA / frames[k][1][1]), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(np.asarray(m.data).reshape(480, 640), png)
    info = got['/camera/camera_info'][0]
    assert (info.distortion_model, info.width, info.height, info.header.frame_id) == \
        ('plumb_bob', 640, 480, 'camera_optical')
    np.testing.assert_allclose(info.k, FR1_K)
    np.testing.assert_allclose(info.d, FR1_D)
    np.testing.assert_allclose(info.p, FR1_K[:3] + [0] + FR1_K[3:6] + [0] + FR1_K[6:] + [0])
    np.testing.assert_allclose(info.r, np.eye(3).ravel())


@need_data
def test_accelerometer_only_imu_marks_the_gyro_unknown(plain):
    bag, _, params = plain
    _, got = read_bag(bag)
    imu = got['/imu/data_raw']
    assert all(m.header.frame_id == 'base_link' and m.orientation_covariance[0] == -1.0
               and m.angular_velocity_covariance[0] == -1.0
               and np.all(vec(m.angular_velocity) == 0.0) for m in imu)
    # by hand: accel (ax, ay, az) of the Kinect -> camera (-ax, -ay, az) -> FLU (az, ax, ay)
    raw = {ns: np.array([float(v) for v in f[1:4]]) for ns, f in rows(DATA / 'accelerometer.txt')}
    for m in (imu[0], imu[len(imu) // 2]):
        ax, ay, az = raw[stamp_ns(m)]
        np.testing.assert_allclose(vec(m.linear_acceleration), [az, ax, ay])
    # the replay parameters: no magnetometer, nothing to align to, the forward mount
    dcm, vs = params['/dcm_node']['ros__parameters'], params['/vslam_node']['ros__parameters']
    assert dcm['use_mag'] is False and dcm['use_sim_time'] is True
    assert vs['align_on_start'] is False and vs['camera_mount_rpy_deg'] == [0.0, 0.0, 0.0]


@need_data
def test_truth_is_base_link_in_map_from_the_camera_pose_with_the_mount(plain, synthetic):
    truth = {ns: f for ns, f in rows(DATA / 'groundtruth.txt')}
    R_mount = Rotation.from_euler('ZYX', [30.0, -5.0, 2.0], degrees=True).as_matrix()
    for (bag, _, _), R_body_cam in ((plain, R_FORWARD), (synthetic, R_mount @ R_FORWARD)):
        _, got = read_bag(bag)
        odo = got['/sim/ground_truth'][40]
        assert (odo.header.frame_id, odo.child_frame_id) == ('map', 'base_link')
        f = truth[stamp_ns(odo)]
        R_world_cam = Rotation.from_quat([float(v) for v in f[4:8]]).as_matrix()
        R_map_base = Rotation.from_quat(quat_xyzw(odo.pose.pose.orientation)).as_matrix()
        np.testing.assert_allclose(R_map_base, R_world_cam @ R_body_cam.T, atol=1e-6)
        np.testing.assert_allclose(vec(odo.pose.pose.position), [float(v) for v in f[1:4]])
        # twist: the body rate in base_link matches the attitude change to the next sample
        nxt = got['/sim/ground_truth'][41]
        R_next = Rotation.from_quat(quat_xyzw(nxt.pose.pose.orientation)).as_matrix()
        dt = (stamp_ns(nxt) - stamp_ns(odo)) * 1e-9
        w = Rotation.from_matrix(R_map_base.T @ R_next).as_rotvec() / dt
        np.testing.assert_allclose(vec(odo.twist.twist.angular), w, atol=0.3)
    # the mount is in the replay parameters as vslam_node's camera_mount_rpy_deg
    vs = synthetic[2]['/vslam_node']['ros__parameters']
    assert vs['camera_mount_rpy_deg'] == [2.0, -5.0, 30.0]


@need_data
def test_synthetic_gyro(synthetic):
    bag, out, params = synthetic
    assert 'SYNTHETIC gyro at 200 Hz' in out and 'seed 7' in out
    _, got = read_bag(bag)
    imu = got['/imu/data_raw']
    ns = np.array([stamp_ns(m) for m in imu])
    first = rows(DATA / 'rgb.txt')[0][0]
    assert ns[0] == first and np.all(np.diff(ns) == 5_000_000)        # 200 Hz on the frames
    assert len(imu) == int(DURATION * 200) + 1
    noise = 1.7e-4 ** 2 * 200
    assert all(m.angular_velocity_covariance[0] == pytest.approx(noise)
               and m.orientation_covariance[0] == -1.0 for m in imu)
    # the gyro minus the truth's body rate is the 2°/s bias (plus white noise and a walk)
    odo = got['/sim/ground_truth']
    t_truth = np.array([stamp_ns(m) for m in odo]) * 1e-9 - first * 1e-9
    w_truth = np.array([vec(m.twist.twist.angular) for m in odo])
    t = (ns - first) * 1e-9
    inside = (t > t_truth[1]) & (t < t_truth[-2])
    w_ref = np.column_stack([np.interp(t[inside] + 0.004, t_truth, w_truth[:, i])
                             for i in range(3)])
    gyro = np.array([vec(m.angular_velocity) for m in imu])[inside]
    bias = np.degrees(np.mean(gyro - w_ref, axis=0))
    assert np.linalg.norm(bias) == pytest.approx(2.0, abs=0.3)
    # the accelerometer linearly interpolated to the gyro's stamps, then to base_link
    acc = rows(DATA / 'accelerometer.txt')
    a_ns = np.array([a for a, _ in acc])
    a = np.array([[float(v) for v in f[1:4]] for _, f in acc])
    k = 37
    want_cam = R_CAM_ACCEL @ [np.interp((ns[k] - first) * 1e-9, (a_ns - first) * 1e-9, a[:, i])
                              for i in range(3)]
    R_body_cam = Rotation.from_euler('ZYX', [30.0, -5.0, 2.0], degrees=True).as_matrix() \
        @ R_FORWARD
    np.testing.assert_allclose(vec(imu[k].linear_acceleration), R_body_cam @ want_cam,
                               atol=1e-9)
    # what was synthesised is said in the parameter file and the bag's metadata
    assert params['/vslam_node']['ros__parameters']['align_on_start'] is True
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert 'SYNTHETIC gyro' in meta['custom_data']['quad_sim.bag_import.imu']
    assert 'SYNTHETIC gyro' in (bag.parent / 'gyro_replay.yaml').read_text()


# -- small folders with faults ------------------------------------------------------------
def small_copy(dst, n_frames=3, colour=False):
    """The first frames of the shared half (truth and accelerometer over them) in dst."""
    dst = pathlib.Path(dst)
    (dst / 'rgb').mkdir(parents=True)
    frames = rows(DATA / 'rgb.txt')[:n_frames]
    lo, hi = frames[0][0] - 200_000_000, frames[-1][0] + 200_000_000
    lines = ['# color images']
    for ns, f in frames:
        lines.append(' '.join(f))
        img = cv2.imread(str(DATA / f[1]), cv2.IMREAD_UNCHANGED)
        if colour:
            img = np.dstack([img, np.roll(img, 1, 0), np.roll(img, 1, 1)])
        cv2.imwrite(str(dst / f[1]), img)
    (dst / 'rgb.txt').write_text('\n'.join(lines) + '\n')
    for name in ('groundtruth.txt', 'accelerometer.txt'):
        keep = [' '.join(f) for ns, f in rows(DATA / name) if lo <= ns <= hi]
        (dst / name).write_text('# ' + name + '\n' + '\n'.join(keep) + '\n')
    return dst


def one_line_error(capsys, argv, *needles, rc=importer.BAD_INPUT):
    got = importer.main([str(a) for a in argv] + ['--quiet'])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert got == rc, err
    assert len(lines) == 1 and 'Traceback' not in err, err
    for n in needles:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


@need_data
def test_small_copy_colour_images_and_calibration_file(tmp_path, capsys):
    ds = small_copy(tmp_path / 'rgbd_dataset_freiburg1_rpy', colour=True)
    cal = tmp_path / 'cam.yaml'
    cal.write_text('image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, '
                   'data: [500, 0, 320, 0, 501, 240, 0, 0, 1]}\ndistortion_model: plumb_bob\n'
                   'distortion_coefficients: {rows: 1, cols: 5, data: [0.1, 0, 0, 0, 0]}\n')
    assert importer.main([str(ds), '-o', str(tmp_path / 'b'), '--quiet', '--calibration',
                          str(cal)]) == 0
    assert f'from {cal}' in capsys.readouterr().out
    _, got = read_bag(tmp_path / 'b')
    np.testing.assert_allclose(got['/camera/camera_info'][0].k, [500, 0, 320, 0, 501, 240,
                                                                 0, 0, 1])
    f = rows(ds / 'rgb.txt')[1][1][1]
    grey = cv2.cvtColor(cv2.imread(str(ds / f), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
    np.testing.assert_array_equal(np.asarray(got['/camera/image_raw'][1].data)
                                  .reshape(480, 640), grey)
    # --intrinsics: 9 numbers
    assert importer.main([str(ds), '-o', str(tmp_path / 'c'), '--quiet', '--intrinsics',
                          '400 401 319 239 0.01 0.02 0 0 0']) == 0
    _, got = read_bag(tmp_path / 'c')
    np.testing.assert_allclose(got['/camera/camera_info'][0].d, [0.01, 0.02, 0, 0, 0])
    np.testing.assert_allclose(got['/camera/camera_info'][0].k[:3], [400, 0, 319])


@need_data
def test_bad_tum_folders_give_one_line_errors_and_code_2(tmp_path, capsys):
    def fresh(name, **kw):
        return small_copy(tmp_path / name / 'rgbd_dataset_freiburg1_rpy', **kw)

    ds = fresh('corrupt')
    gt = ds / 'groundtruth.txt'
    lines = gt.read_text().splitlines()
    lines[5] = lines[5][:20]                                   # a cut line
    gt.write_text('\n'.join(lines) + '\n')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b1'], f'{gt}:6:')
    assert not (tmp_path / 'b1').exists()

    ds = fresh('badstamp')
    rgb = ds / 'rgb.txt'
    rgb.write_text(rgb.read_text().replace('1305031229.564425 ', '1305031229.5644x5 ', 1))
    one_line_error(capsys, [ds, '-o', tmp_path / 'b2'], f'{rgb}:3:')

    ds = fresh('nopng')
    png = ds / rows(ds / 'rgb.txt')[1][1][1]
    png.unlink()
    one_line_error(capsys, [ds, '-o', tmp_path / 'b3'], png, 'missing')

    ds = fresh('badpng')
    png = ds / rows(ds / 'rgb.txt')[2][1][1]
    png.write_bytes(b'not a png')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b4'], png, 'unreadable')
    assert not (tmp_path / 'b4').exists()              # no half-written bag left behind

    ds = fresh('notruth')
    (ds / 'groundtruth.txt').unlink()
    one_line_error(capsys, [ds, '-o', tmp_path / 'b5', '--synthetic-gyro'],
                   ds / 'groundtruth.txt', 'synthetic gyro')

    ds = fresh('cal')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b6', '--calibration', tmp_path / 'no.yaml'],
                   tmp_path / 'no.yaml', 'cannot read')
    (tmp_path / 'small.yaml').write_text(
        'image_width: 320\nimage_height: 240\ncamera_matrix: {rows: 3, cols: 3, data: '
        '[250, 0, 160, 0, 250, 120, 0, 0, 1]}\n')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b7', '--calibration',
                            tmp_path / 'small.yaml'], 'small.yaml', '320x240', '640x480')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b8', '--intrinsics', '1 2 3'],
                   '--intrinsics', '4 or 8 or 9')
    one_line_error(capsys, [ds, '-o', tmp_path / 'b9', '--mount-rpy', '1 2'], '--mount-rpy')

    unnamed = small_copy(tmp_path / 'unnamed' / 'sequence')
    one_line_error(capsys, [unnamed, '-o', tmp_path / 'b10'], str(unnamed),
                   'no calibration', '--intrinsics')
    assert importer.main([str(unnamed), '-o', str(tmp_path / 'b11'), '--quiet',
                          '--no-images']) == 0                 # no camera: no calibration
    capsys.readouterr()

    # options of the other layout: usage errors (code 2)
    for argv in ([ds, '-o', tmp_path / 'b12', '--imu-rotation', 'identity'],
                 [ds, '-o', tmp_path / 'b13', '--gyro-seed', '3'],
                 [DATA.parent / 'euroc_v101_micro', '-o', tmp_path / 'b14', '--synthetic-gyro']):
        with pytest.raises(SystemExit) as exc:
            importer.main([str(a) for a in argv])
        assert exc.value.code == 2
        assert 'Traceback' not in capsys.readouterr().err


@need_data
def test_cli_exit_code_2(tmp_path):
    ds = small_copy(tmp_path / 'rgbd_dataset_freiburg1_rpy')
    acc = ds / 'accelerometer.txt'
    acc.write_text(acc.read_text() + '1305031299.0 0.1 nine 0.3\n')
    res = subprocess.run([sys.executable, '-m', 'quad_sim.bag.importer', str(ds), '-o',
                          str(tmp_path / 'bag')], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f'{acc}:' in lines[0] and 'Traceback' not in res.stderr
    shutil.rmtree(ds)
