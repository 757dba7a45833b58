"""rotation_sequence: infinite-homography warps of a real frame with exact attitude truth."""
import math
import pathlib
import subprocess
import sys

import cv2
import numpy as np
import pytest

from quad_sim import rotation_sequence as rs

DESK = pathlib.Path(rs.DESK)
EUROC = pathlib.Path(rs.EUROC)
need_desk = pytest.mark.skipif(not (DESK / 'camera.yaml').is_file(), reason='no desk data')
need_euroc = pytest.mark.skipif(not (EUROC / 'mav0/cam0/sensor.yaml').is_file(),
                                reason='no EuRoC data')

K_SMALL = np.array([[110.0, 0.0, 81.3], [0.0, 108.0, 59.6], [0.0, 0.0, 1.0]])
D_PLUMB = np.array([-0.28, 0.07, 2e-4, -3e-4, 0.0])
W, H = 160, 120


def dots_image(points, sigma=1.6, shape=(H, W)):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    img = np.zeros(shape)
    for u, v in points:
        img += 220.0 * np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * sigma ** 2))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def centroid(img, u, v, r=6):
    """Intensity centroid of the blob near (u, v)."""
    u0, v0 = int(round(u)), int(round(v))
    win = img[v0 - r:v0 + r + 1, u0 - r:u0 + r + 1].astype(float)
    yy, xx = np.mgrid[v0 - r:v0 + r + 1, u0 - r:u0 + r + 1]
    return np.array([(win * xx).sum() / win.sum(), (win * yy).sum() / win.sum()])


def small_seq(img, D, distortion='none', **kw):
    kw.setdefault('noise_std', 0.0)
    kw.setdefault('profile', 'static')
    kw.setdefault('duration', 1.0)
    return rs.RotationSequence(img, K_SMALL, D, distortion=distortion, **kw)


# -- geometry -------------------------------------------------------------------------------
@need_euroc
def test_identity_reproduces_the_source_euroc_keep():
    img, K, D = rs.load_euroc_cam0()
    seq = rs.RotationSequence(img, K, D, profile='static', duration=0.5, noise_std=0.0)
    assert seq.camera.width == 752 and seq.camera.height == 480
    assert seq.undistort_residual_px < 1e-6
    out, ok = seq.warp(np.eye(3))
    assert ok.all()
    assert np.abs(out - img).max() < 0.05        # float32 maps ~1e-4 px from the grid
    _, frame, R, ok = next(seq.frames(with_mask=True))
    assert np.array_equal(frame, img) and np.allclose(R, np.eye(3))


@need_desk
def test_identity_reproduces_the_source_desk_rational_keep():
    img, K, D = rs.load_desk()
    assert D.size == 8
    seq = rs.RotationSequence(img, K, D, profile='static', duration=0.5, noise_std=0.0)
    assert seq.camera.distortion_model == 'rational_polynomial'
    out, ok = seq.warp(np.eye(3))
    assert ok.all() and np.abs(out - img).max() < 0.05


def test_dot_moves_by_the_infinite_homography_pinhole():
    """D = 0 and distortion none: u_k = K R_camk_cam0 K^-1 u_0, to < 0.1 px."""
    pts = [(60.2, 50.7), (95.6, 70.1), (80.0, 40.3), (50.5, 75.5)]
    seq = small_seq(dots_image(pts), np.zeros(5))
    Ki = np.linalg.inv(K_SMALL)
    worst = 0.0
    for rpy in [(0.04, -0.03, 0.05), (-0.06, 0.02, -0.03), (0.2, 0.0, 0.0)]:
        R = rs.euler_to_rot(*rpy)                       # R_cam0_camk
        out, _ = seq.warp(R)
        for u0 in pts:
            p = K_SMALL @ R.T @ Ki @ np.array([u0[0], u0[1], 1.0])
            pred = p[:2] / p[2]
            if not (8 < pred[0] < W - 8 and 8 < pred[1] < H - 8):
                continue
            worst = max(worst, np.abs(centroid(out, *pred) - pred).max())
    assert worst < 0.1


def test_dot_moves_by_distort_rotate_undistort_keep():
    """Distorted source and output: u_k = distort(K R_camk_cam0 undistort(u_0))."""
    pts = [(60.2, 50.7), (95.6, 70.1), (80.0, 40.3), (110.5, 55.5)]
    seq = small_seq(dots_image(pts), D_PLUMB, distortion='keep')
    worst = 0.0
    for rpy in [(0.03, -0.04, 0.05), (-0.05, 0.03, -0.02)]:
        R = rs.euler_to_rot(*rpy)
        out, _ = seq.warp(R)
        for u0 in pts:
            d0 = seq.source_camera.unproject(np.array([u0]))[0]
            pred = seq.camera.project((R.T @ d0)[None])[0]
            if not (8 < pred[0] < W - 8 and 8 < pred[1] < H - 8):
                continue
            worst = max(worst, np.abs(centroid(out, *pred) - pred).max())
    assert worst < 0.1


@need_desk
def test_real_texture_matches_cv2_warp_perspective():
    """Whole-image check on real texture: pinhole source, the warp equals cv2's homography."""
    img, K, _ = rs.load_desk()
    seq = rs.RotationSequence(img, K, np.zeros(5), profile='static', duration=0.5,
                              noise_std=0.0, distortion='none')
    R = rs.euler_to_rot(0.05, 0.03, -0.04)
    out, ok = seq.warp(R)
    Hm = K @ R.T @ np.linalg.inv(K)                     # source pixel -> output pixel
    ref = cv2.warpPerspective(img.astype(np.float32), Hm, (320, 240), flags=cv2.INTER_LINEAR)
    inner = ok.copy()
    inner[:3], inner[-3:], inner[:, :3], inner[:, -3:] = False, False, False, False
    inner &= cv2.erode(ok.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert inner.mean() > 0.7
    diff = np.abs(out - ref)[inner]
    assert diff.mean() < 0.3 and diff.max() < 3.0
    # and real texture moves where predicted: Lucas-Kanade tracks of corners vs the
    # prediction d_k = R^T d_0 of each corner (the tracker's own error is ~0.01-0.02 px)
    for ang in (0.012, -0.02):
        R = rs.euler_to_rot(0.0, ang, 0.01)                # mostly a pan (camera y axis)
        moved, _ = seq.warp(R)
        p0 = cv2.goodFeaturesToTrack(img, 60, 0.01, 8)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img, np.rint(moved).astype(np.uint8), p0, None,
                                             winSize=(15, 15), criteria=(3, 50, 1e-4))
        pred = seq.camera.project(seq.source_camera.unproject(p0.reshape(-1, 2)) @ R)
        err = np.abs(p1.reshape(-1, 2) - pred)[st.ravel() == 1]
        assert len(err) > 30
        assert np.median(err) < 0.05 and np.percentile(err, 90) < 0.1


def test_maps_match_opencv_project_points():
    seq = small_seq(np.zeros((H, W), np.uint8), D_PLUMB, distortion='keep')
    R = rs.euler_to_rot(0.1, -0.05, 0.08)
    mx, my, ok = seq.maps(R)
    d0 = seq._rays @ R.T
    p, _ = cv2.projectPoints(d0, np.zeros(3), np.zeros(3), K_SMALL, D_PLUMB)
    p = p.reshape(H, W, 2)
    # (the outer half pixel of the source, valid but clamped to the edge pixel, left out)
    inner = ok & (p[..., 0] >= 0) & (p[..., 0] <= W - 1) & (p[..., 1] >= 0) & (p[..., 1] <= H - 1)
    assert inner.mean() > 0.5
    assert np.abs(p[..., 0] - mx)[inner].max() < 2e-3
    assert np.abs(p[..., 1] - my)[inner].max() < 2e-3


@need_desk
def test_strong_rational_lens_round_trip_and_opencv_agreement():
    _, K, D = rs.load_desk()
    cam = rs.CameraModel(320, 240, K, D, 'rational_polynomial')
    uv = np.array([[0.0, 0.0], [319.0, 239.0], [0.0, 239.0], [160.0, 3.0], [162.0, 125.0]])
    rays = cam.unproject(uv)
    assert np.abs(cam.project(rays) - uv).max() < 1e-6
    p, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)
    assert np.abs(p.reshape(-1, 2) - uv).max() < 1e-6


def test_out_of_source_pixels_are_flagged_and_filled():
    img = np.full((H, W), 200, np.uint8)
    seq = small_seq(img, np.zeros(5), fill=0)
    out, ok = seq.warp(rs.euler_to_rot(0.0, 0.0, 0.3))   # large rotation: part uncovered
    assert 0.2 < ok.mean() < 0.95
    assert np.all(out[~ok] == 0) and np.all(np.abs(out[ok] - 200) < 1e-3)
    # behind the source camera: nothing valid
    _, ok = seq.warp(rs.euler_to_rot(0.0, math.pi, 0.0))
    assert not ok.any()


def test_body_rotation_moves_the_image_the_right_way():
    """Forward camera: yaw left (+z) moves the scene right; pitch + (nose down) moves it up."""
    seq = small_seq(dots_image([(K_SMALL[0, 2], K_SMALL[1, 2])]), np.zeros(5))
    a = math.radians(5.0)
    for body, expect in [((0.0, 0.0, a), (K_SMALL[0, 0] * math.tan(a), 0.0)),
                         ((0.0, a, 0.0), (0.0, -K_SMALL[1, 1] * math.tan(a)))]:
        seq.R_map_body0 = np.eye(3)
        seq.profile = rs.CallableProfile(lambda t, b=body: b)
        out, _ = seq.warp(seq.R_cam0_camk(0.0))
        pred = np.array([K_SMALL[0, 2] + expect[0], K_SMALL[1, 2] + expect[1]])
        assert np.abs(centroid(out, *pred) - pred).max() < 0.1


def test_output_sizes_crop_and_scale():
    img = np.zeros((480, 752), np.uint8)
    K = np.array([[458.654, 0, 367.215], [0, 457.296, 248.375], [0, 0, 1.0]])
    seq = rs.RotationSequence(img, K, D_PLUMB[:4], size=(640, 480), profile='static',
                              duration=0.1)
    cam = seq.camera
    assert (cam.width, cam.height) == (640, 480) and seq.crop_offset == (56, 0)
    assert cam.K[0, 2] == pytest.approx(367.215 - 56) and cam.K[1, 2] == pytest.approx(248.375)
    assert cam.D.shape == (5,) and cam.distortion_model == 'plumb_bob'
    small = rs.RotationSequence(img[:240, :320], K_SMALL, np.zeros(5), size=(640, 480),
                                profile='static', duration=0.1, distortion='none')
    assert small.scale == 2.0
    assert small.camera.K[0, 0] == pytest.approx(220.0)
    assert small.camera.K[0, 2] == pytest.approx(2 * (81.3 + 0.5) - 0.5)
    with pytest.raises(rs.RotationSequenceError):
        rs.RotationSequence(img, K, D_PLUMB, size=(800, 480), duration=0.1)


def test_scaled_output_geometry():
    """A 2x output is the source geometry at twice the resolution (a dot lands at 2u + 0.5)."""
    u0 = (70.3, 55.8)
    src = dots_image([u0], sigma=2.0)
    seq = rs.RotationSequence(src, K_SMALL, np.zeros(5), size=(2 * W, 2 * H), noise_std=0.0,
                              profile='static', duration=0.1, distortion='none')
    out, ok = seq.warp(np.eye(3))
    pred = np.array([2 * (u0[0] + 0.5) - 0.5, 2 * (u0[1] + 0.5) - 0.5])
    assert ok.all() and np.abs(centroid(out, *pred, r=10) - pred).max() < 0.1


# -- motion profiles and truth --------------------------------------------------------------
def _rates_deg(seq, n=10001):
    t = np.linspace(0.0, seq.duration, n)
    return t, np.degrees(np.linalg.norm(seq.body_rate(t), axis=1))


def _angles_deg(seq, t):
    return np.degrees(np.array([rs.rot_to_euler(r) for r in seq.truth(t)]))


@pytest.mark.parametrize('name, max_rate, amp_lo, amp_hi', [
    ('slow', 5.0, 3.0, 5.0), ('hand', 40.0, 4.0, 9.5), ('fast', 60.0, 10.0, 30.0)])
def test_profile_rates_and_amplitudes(name, max_rate, amp_lo, amp_hi):
    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile=name, duration=10.0,
                    seed=1)
    t, rate = _rates_deg(seq)
    assert rate.max() <= max_rate + 1e-3
    if name == 'fast':
        assert rate.max() > 59.0                       # reaches ~60 deg/s
    amp = np.abs(_angles_deg(seq, t)).max(axis=0)
    assert np.all(amp >= amp_lo) and np.all(amp <= amp_hi)
    hold = t < 0.5
    assert np.all(rate[hold] == 0.0) and np.allclose(seq.truth(t[hold]), np.eye(3))


def test_static_profile_and_seed_determinism():
    z = np.zeros((H, W), np.uint8)
    s = small_seq(z, np.zeros(5), profile='static', duration=2.0)
    assert np.allclose(s.truth(np.linspace(0, 2, 50)), np.eye(3)) and _rates_deg(s)[1].max() == 0
    a = small_seq(z, np.zeros(5), profile='hand', seed=4, duration=3.0)
    b = small_seq(z, np.zeros(5), profile='hand', seed=4, duration=3.0)
    c = small_seq(z, np.zeros(5), profile='hand', seed=5, duration=3.0)
    assert np.array_equal(a.truth(2.5), b.truth(2.5))
    assert not np.allclose(a.truth(2.5), c.truth(2.5))


def test_analytic_body_rate_equals_finite_difference_of_truth():
    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile='fast', duration=10.0)
    h = 1e-5
    for t in (0.7, 2.3, 4.9, 7.77):
        num = rs.rot_log(seq.truth(t - h).T @ seq.truth(t + h)) / (2 * h)
        assert np.abs(num - seq.body_rate(t)).max() < 1e-6


@pytest.mark.parametrize('name', ['hand', 'fast'])
def test_integrated_gyro_reproduces_truth(name):
    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile=name, duration=10.0,
                    seed=2)
    t, gyro, accel = seq.imu(rate=200.0)
    assert len(t) == 2001 and t[0] == 0.0 and t[-1] == pytest.approx(10.0)
    truth = seq.truth(t)
    R = np.eye(3)
    worst = 0.0
    dt = t[1] - t[0]
    for k in range(len(t) - 1):
        w0, w1 = gyro[k], gyro[k + 1]
        R = R @ rs.rot_exp(0.5 * (w0 + w1) * dt + dt * dt / 12.0 * np.cross(w0, w1))
        if k % 20 == 19:
            worst = max(worst, rs.angle_between(R, truth[k + 1]))
    assert math.degrees(worst) < 0.01
    # accel: specific force of a still vehicle, R^T [0, 0, g]
    assert np.allclose(np.linalg.norm(accel, axis=1), rs.G)
    assert np.allclose(accel, np.einsum('nji,j->ni', truth, [0.0, 0.0, rs.G]))


def test_accel_points_up_when_level_and_noise_options():
    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile='static', duration=1.0)
    t, gyro, accel = seq.imu(rate=200.0)
    assert np.allclose(accel, [0.0, 0.0, 9.81]) and np.allclose(gyro, 0.0)
    _, g2, a2 = seq.imu(rate=200.0, gyro_noise=0.01, accel_noise=0.1, gyro_bias=[0.0, 0.0, 0.02])
    assert abs(g2[:, 2].mean() - 0.02) < 0.003 and 0.007 < g2[:, 0].std() < 0.013
    assert 0.07 < a2[:, 0].std() < 0.13


def test_custom_profile_callable():
    def spin(t):
        return (0.0, 0.0, 0.2 * t)                   # yaw at 0.2 rad/s

    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile=spin, duration=2.0)
    assert np.allclose(seq.body_rate(1.0), [0.0, 0.0, 0.2], atol=1e-7)
    assert rs.angle_between(seq.truth(1.5), rs.euler_to_rot(0, 0, 0.3)) < 1e-12
    mat = small_seq(np.zeros((H, W), np.uint8), np.zeros(5),
                    profile=lambda t: rs.euler_to_rot(0.1 * t, 0.0, 0.0), duration=2.0)
    assert np.allclose(mat.body_rate(0.5), [0.1, 0.0, 0.0], atol=1e-7)


def test_reference_pose_and_mount():
    R0 = rs.euler_to_rot(0.1, -0.2, 1.0)
    mount = rs.euler_to_rot(0.0, 0.3, 0.0) @ rs.R_BODY_CAM_FORWARD
    seq = small_seq(np.zeros((H, W), np.uint8), np.zeros(5), profile='hand', duration=3.0,
                    R_map_body0=R0, R_body_cam=mount)
    assert np.allclose(seq.truth(0.0), R0)
    assert np.allclose(seq.R_cam0_camk(0.0), np.eye(3))
    t = 2.2
    expect = (R0 @ mount).T @ seq.truth(t) @ mount
    assert np.allclose(seq.R_cam0_camk(t), expect)
    with pytest.raises(rs.RotationSequenceError):
        small_seq(np.zeros((H, W), np.uint8), np.zeros(5), R_body_cam=np.ones((3, 3)))


# -- frames ---------------------------------------------------------------------------------
def test_frames_times_noise_and_blur():
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (H, W)).astype(np.uint8), (0, 0), 1.5)
    seq = rs.RotationSequence(tex, K_SMALL, np.zeros(5), profile='fast', duration=1.0,
                              fps=20.0, noise_std=2.0, seed=3, hold=0.2)
    frames = list(seq.frames())
    assert len(frames) == 20 == len(seq)
    t, img, R = frames[7]
    assert t == pytest.approx(7 / 20) and img.dtype == np.uint8 and img.shape == (H, W)
    assert np.array_equal(R, seq.truth(t))
    again = rs.RotationSequence(tex, K_SMALL, np.zeros(5), profile='fast', duration=1.0,
                                fps=20.0, noise_std=2.0, seed=3, hold=0.2)
    assert np.array_equal(again.frame(7)[1], img)          # deterministic by seed
    clean, ok = seq.render(t)
    resid = (img.astype(float) - clean)[ok]
    assert 1.7 < resid.std() < 2.3
    blurred = rs.RotationSequence(tex, K_SMALL, np.zeros(5), profile='fast', duration=1.0,
                                  fps=20.0, noise_std=0.0, seed=3, hold=0.2,
                                  blur_exposure=0.04)
    sharp, ok1 = seq.render(0.9)
    soft, ok2 = blurred.render(0.9)
    m = ok1 & ok2
    grad = [np.abs(np.diff(x, axis=1))[m[:, 1:]].mean() for x in (sharp, soft)]
    assert grad[1] < 0.9 * grad[0]
    # blur during the still hold changes nothing
    assert np.abs(blurred.render(0.1)[0] - seq.render(0.1)[0]).max() < 1e-3


def test_bad_arguments_raise_clear_errors():
    z = np.zeros((H, W), np.uint8)
    for kw in [dict(profile='wobbly'), dict(distortion='maybe'), dict(duration=0.0)]:
        with pytest.raises(rs.RotationSequenceError):
            rs.RotationSequence(z, K_SMALL, np.zeros(5), **kw)
    with pytest.raises(rs.RotationSequenceError):
        rs.RotationSequence(z, K_SMALL, np.zeros(6))
    with pytest.raises(rs.RotationSequenceError):
        rs.RotationSequence(z.astype(float), K_SMALL, np.zeros(5))


# -- loaders and the command line -----------------------------------------------------------
@need_euroc
def test_load_euroc_and_desk_calibrations():
    img, K, D = rs.load_euroc_cam0(index=3)
    assert img.shape == (480, 752) and img.dtype == np.uint8
    assert K[0, 0] == pytest.approx(458.654) and D.shape == (5,) and D[4] == 0.0
    if (DESK / 'camera.yaml').is_file():
        img, K, D = rs.load_desk(index=10)
        assert img.shape == (240, 320) and K[0, 2] == 162.0 and D.shape == (8,)


def _write_source(tmp_path):
    rng = np.random.default_rng(1)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (H, W)).astype(np.uint8), (0, 0), 1.2)
    cv2.imwrite(str(tmp_path / 'src.png'), tex)
    cam = rs.CameraModel(W, H, K_SMALL, D_PLUMB, 'plumb_bob')
    (tmp_path / 'camera.yaml').write_text(cam.to_yaml())
    return tmp_path / 'src.png'


def test_cli_writes_a_contract_bag(tmp_path, capsys):
    from rosbags.highlevel import AnyReader
    from quad_sim.bag.common import make_typestore, qos_names

    src = _write_source(tmp_path)
    out = tmp_path / 'bag'
    rc = rs.main(['--source', str(src), '--profile', 'hand', '--duration', '1.0', '--fps',
                  '10', '--quiet', '-o', str(out)])
    assert rc == 0, capsys.readouterr().err
    seq = rs.RotationSequence(cv2.imread(str(src), cv2.IMREAD_GRAYSCALE), K_SMALL, D_PLUMB,
                              profile='hand', duration=1.0, fps=10.0)
    store = make_typestore()
    with AnyReader([out], default_typestore=store) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            '/imu/data_raw': 'sensor_msgs/msg/Imu', '/camera/image_raw': 'sensor_msgs/msg/Image',
            '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
            '/sim/ground_truth': 'nav_msgs/msg/Odometry'}
        counts = {t: c.msgcount for t, c in conns.items()}
        assert counts == {'/imu/data_raw': 201, '/camera/image_raw': 10,
                          '/camera/camera_info': 10, '/sim/ground_truth': 201}
        assert qos_names(conns['/camera/image_raw'].ext.offered_qos_profiles[0])[0] \
            == 'best_effort'
        assert qos_names(conns['/sim/ground_truth'].ext.offered_qos_profiles[0])[:2] \
            == ('reliable', 'volatile')
        img_stamps, info_stamps = [], []
        for conn, ts, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            assert ts == ns and ns >= 1_000_000_000_000
            t = (ns - 1_000_000_000_000) * 1e-9
            if conn.topic == '/sim/ground_truth':
                o = m.pose.pose.orientation
                assert m.header.frame_id == 'map' and m.child_frame_id == 'base_link'
                assert np.allclose([o.w, o.x, o.y, o.z], seq.truth_quat(t), atol=1e-9)
                w = m.twist.twist.angular
                assert np.allclose([w.x, w.y, w.z], seq.body_rate(t), atol=1e-9)
            elif conn.topic == '/imu/data_raw':
                assert m.header.frame_id == 'base_link' and m.orientation_covariance[0] == -1.0
                a = m.linear_acceleration
                assert math.isclose(math.hypot(a.x, a.y, a.z), 9.81, rel_tol=1e-9)
            elif conn.topic == '/camera/image_raw':
                assert (m.encoding, m.width, m.height, m.step) == ('mono8', W, H, W)
                assert m.header.frame_id == 'camera_optical'
                img_stamps.append(ns)
                if len(img_stamps) == 4:
                    expect = seq.frame(3)[1]
                    assert np.array_equal(np.asarray(m.data).reshape(H, W), expect)
            else:
                assert m.distortion_model == 'plumb_bob' and np.allclose(m.d, D_PLUMB)
                assert np.allclose(np.asarray(m.k).reshape(3, 3), K_SMALL)
                info_stamps.append(ns)
        assert img_stamps == info_stamps and len(img_stamps) == 10
    assert rs.main(['--source', str(src), '-o', str(out), '--quiet']) == 1   # exists


def test_cli_writes_a_folder(tmp_path, capsys):
    src = _write_source(tmp_path)
    out = tmp_path / 'seq'
    rc = rs.main(['--source', str(src), '--calibration', str(tmp_path / 'camera.yaml'),
                  '--profile', 'slow', '--duration', '0.5', '--fps', '10', '--distortion',
                  'none', '--size', '100x80', '--masks', '--quiet', '--folder', str(out)])
    assert rc == 0, capsys.readouterr().err
    frames = sorted((out / 'frames').glob('*.png'))
    assert len(frames) == 5 and frames[0].name == '1000.000000000.png'
    assert len(list((out / 'masks').glob('*.png'))) == 5
    K, D, model, size = rs.load_calibration(out / 'camera.yaml')
    assert size == (100, 80) and model == 'plumb_bob' and not D.any()
    assert K[0, 2] == pytest.approx(81.3 - 30) and K[1, 2] == pytest.approx(59.6 - 20)
    rows = [r.split() for r in (out / 'truth.tum').read_text().splitlines()
            if not r.startswith('#')]
    assert len(rows) == 5 and all(len(r) == 8 for r in rows)
    q = np.array(rows[0][4:], float)
    assert np.allclose(q, [0, 0, 0, 1])
    imu = np.loadtxt(out / 'imu.csv', delimiter=',', comments='#')
    assert imu.shape == (101, 7) and np.allclose(imu[0, 4:], [0, 0, 9.81])


def test_cli_bad_input_one_line_error(tmp_path, capsys):
    src = _write_source(tmp_path)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('camera_matrix: {data: [1, 2]}\nimage_width: 160\nimage_height: 120\n')
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(rs.CameraModel(640, 480, K_SMALL, D_PLUMB).to_yaml())
    cases = [['--source', str(tmp_path / 'missing.png')],
             ['--source', str(src), '--calibration', str(bad)],
             ['--source', str(src), '--calibration', str(tmp_path / 'nope.yaml')],
             ['--source', str(src), '--calibration', str(wrong)],
             ['--source', str(tmp_path), '--index', '5'],
             ['--source', str(src), '--size', '400x200']]
    for i, args in enumerate(cases):
        capsys.readouterr()
        assert rs.main(args + ['--quiet', '-o', str(tmp_path / f'o{i}')]) == 1
        err = capsys.readouterr().err.strip()
        assert err.startswith('rotation_sequence: ') and '\n' not in err, err
        assert not (tmp_path / f'o{i}').exists()
    # as a program (python -m): non-zero exit, one line, no traceback
    exe = [sys.executable, '-m', 'quad_sim.rotation_sequence']
    r = subprocess.run(exe + ['--source', str(tmp_path / 'missing.png'), '-o',
                              str(tmp_path / 'x')], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and 'Traceback' not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
