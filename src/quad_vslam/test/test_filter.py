"""The filter on synthetic and real frames; feature-initialisation covariance by Monte Carlo."""
import glob
import os

import numpy as np
import pytest

from quad_vslam import features as feat
from quad_vslam import quaternion as quat
from quad_vslam import slam
from quad_vslam.calibration import load_calibration
from quad_vslam.camera_model import CameraModel

from scene import BoxScene, camera_pose, gimbal_attitude  # noqa: I100

DESK = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.dirname(os.path.abspath(__file__)))))), 'shared', 'data', 'monoslam_desk')


def test_feature_init_covariance_monte_carlo():
    cam = CameraModel(640, 480, 500.0, 500.0, 320.0, 240.0, [-0.2, 0.05, 0, 0, 0])
    rng = np.random.default_rng(1)
    r = np.array([0.2, -0.1, 0.05])
    q = quat.normalize(np.array([0.95, 0.05, 0.2, -0.1]))
    uv = np.array([500.0, 120.0])
    # camera covariance on r and q (small so that linearisation holds)
    Pc = np.zeros((13, 13))
    A = rng.normal(size=(7, 7)) * 0.01
    Pc[:7, :7] = A @ A.T
    Pc[7:, 7:] = np.eye(6) * 1e-2
    pixel_var, rho_var = 0.25, 0.5
    h, Jh = cam.ray(uv[None], jacobian=True)
    y, dy_dr, dy_dq, dy_dh = feat.init_from_ray(r, q, h[0], 0.1)
    Jc = np.zeros((6, 13))
    Jc[:, :3] = dy_dr
    Jc[:, 3:7] = dy_dq
    P = feat.augment_covariance(Pc, Jc, dy_dh @ Jh[0], pixel_var, rho_var)
    n = 20000
    L = np.linalg.cholesky(Pc[:7, :7] + 1e-15 * np.eye(7))
    samples = np.empty((n, 6))
    dxs = rng.normal(size=(n, 7)) @ L.T
    for k in range(n):
        rr = r + dxs[k, :3]
        qq = q + dxs[k, 3:7]        # the filter's additive quaternion error
        pix = uv + rng.normal(0, np.sqrt(pixel_var), 2)
        yy = feat.init_from_ray(rr, qq, cam.ray(pix[None])[0], 0.1)[0]
        samples[k] = yy
    samples[:, 5] += rng.normal(0, np.sqrt(rho_var), n)
    C = np.cov(samples.T)
    Pyy = P[13:, 13:]
    np.testing.assert_allclose(np.sqrt(np.diag(C)), np.sqrt(np.diag(Pyy)), rtol=0.05)
    corr = C / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    corr_p = Pyy / np.sqrt(np.outer(np.diag(Pyy), np.diag(Pyy)))
    np.testing.assert_allclose(corr, corr_p, atol=0.05)
    # cross-covariance with the camera pose
    cross = (samples - samples.mean(0)).T @ dxs / n
    np.testing.assert_allclose(cross, P[13:, :7], atol=0.05 * np.sqrt(np.max(np.diag(Pyy))
                                                                      * np.max(np.diag(Pc))))


def test_align_reset_and_frames():
    cam = CameraModel(320, 240, 250.0, 250.0, 160.0, 120.0)
    v = slam.Vslam(cam)
    # without align: base_link level at zero yaw, camera looking along map +x
    np.testing.assert_allclose(v.attitude(), quat.IDENTITY, atol=1e-12)
    R_map_cam = quat.to_rotation(quat.mul(v.q_map_W, v.x[3:7]))
    np.testing.assert_allclose(R_map_cam[:, 2], [1, 0, 0], atol=1e-12)   # optical z = east
    np.testing.assert_allclose(R_map_cam[:, 1], [0, 0, -1], atol=1e-12)  # optical y = down
    q_imu = quat.from_euler_rpy(0.1, -0.2, 1.0)
    v.align(q_imu)
    assert quat.angle_between(v.attitude(), q_imu) < 1e-12
    v.x[3:7] = quat.from_euler_rpy(0.05, 0.0, 0.0)      # the filter rotated its camera
    q_now = v.attitude()
    v.reset()
    assert quat.angle_between(v.attitude(), q_now) < 1e-12
    assert v.reset_count == 1 and len(v.feats) == 0
    with pytest.raises(ValueError):
        v.feed_frame(0.0, np.zeros((100, 100), np.uint8))
    img = np.zeros((240, 320), np.uint8)
    v.feed_frame(1.0, img)
    with pytest.raises(ValueError):
        v.feed_frame(1.0, img)


def test_realign_equals_align_at_that_time():
    """A late alignment (realign with the attitude reported then) gives the same frame as
    `align` applied at that time, whatever the filter did in between."""
    cam = CameraModel(320, 240, 250.0, 250.0, 160.0, 120.0)
    now, late = slam.Vslam(cam), slam.Vslam(cam)
    q_cam_then = quat.from_euler_rpy(0.02, -0.03, 0.1)
    q_cam_later = quat.from_euler_rpy(-0.1, 0.2, 0.4)
    q_imu = quat.from_euler_rpy(0.1, -0.2, 1.0)
    for v in (now, late):
        v.x[0:3] = [0.1, -0.2, 0.3]
        v.x[3:7] = q_cam_then
    now.align(q_imu)
    q_then = late.attitude()
    for v in (now, late):
        v.x[3:7] = q_cam_later                              # the filter moves on
    late.realign(q_then, q_imu)
    assert quat.angle_between(late.attitude(), now.attitude()) < 1e-12
    np.testing.assert_allclose(late.position(), now.position(), atol=1e-12)
    assert quat.angle_between(late.attitude(), q_imu) > 0.1   # not simply set to q_imu


def _run_synthetic(cam, scene, duration, rate, cfg=None, noise=2.0):
    v = slam.Vslam(cam, cfg)
    q0 = gimbal_attitude(0.0)
    v.align(q0)
    errs, nees, states, matched = [], [], [], []
    for k in range(int(duration * rate)):
        t = k / rate
        q_true = gimbal_attitude(t)
        R_wc, C = camera_pose(q_true)
        img = scene.render(R_wc, C, noise)
        res = v.feed_frame(t, img)
        # attitude error in the map frame, small angle
        dq = quat.mul(q_true, quat.conj(res.q_map_body))
        e = quat.to_rotvec(dq)
        errs.append(np.degrees(quat.to_euler_rpy(res.q_map_body)
                               - quat.to_euler_rpy(q_true)))
        Ca = res.cov6[3:, 3:]
        nees.append(float(e @ np.linalg.solve(Ca + 1e-14 * np.eye(3), e)))
        states.append(res.state)
        matched.append(res.features_matched)
    errs = (np.asarray(errs) + 180.0) % 360.0 - 180.0
    return errs, np.asarray(nees), np.asarray(states), np.asarray(matched)


def test_synthetic_gimbal_recovers_rotation():
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5, [-0.15, 0.03, 0, 0, 0])
    scene = BoxScene(cam)
    errs, nees, states, matched = _run_synthetic(cam, scene, duration=6.0, rate=30.0)
    rms = np.sqrt(np.mean(errs[5:] ** 2, axis=0))
    assert np.count_nonzero(states == slam.LOST) == 0
    assert np.median(matched) >= 6
    assert np.all(rms < [0.5, 0.5, 0.8]), rms
    assert np.max(np.abs(errs)) < 2.0


def test_synthetic_gimbal_consistency():
    # With R matching the real matching noise of the rendered images (~1 px²) the filter is
    # consistent: mean attitude NEES (3 dof) near or below 3, never far above.
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5)
    scene = BoxScene(cam, seed=5)
    cfg = slam.VslamConfig(pixel_var=1.0)
    errs, nees, states, matched = _run_synthetic(cam, scene, 4.0, 30.0, cfg)
    assert np.count_nonzero(states == slam.LOST) == 0
    assert 0.1 < np.mean(nees[10:]) < 6.0, np.mean(nees[10:])
    assert np.percentile(nees[10:], 95) < 12.0


def test_divergence_detection_and_reinit():
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5)
    scene = BoxScene(cam)
    v = slam.Vslam(cam)
    for k in range(5):
        R_wc, C = camera_pose(quat.IDENTITY)
        res = v.feed_frame(k / 30, scene.render(R_wc, C, 1.0))
    assert res.state == slam.TRACKING
    q_before = v.attitude()
    v.P[20, 20] = np.nan                      # corrupt the covariance
    res = v.feed_frame(5 / 30, scene.render(R_wc, C, 1.0))
    assert res.state == slam.LOST
    assert v.reset_count == 1
    assert quat.angle_between(res.q_map_body, q_before) < 1e-6
    res = v.feed_frame(6 / 30, scene.render(R_wc, C, 1.0))
    res = v.feed_frame(7 / 30, scene.render(R_wc, C, 1.0))
    assert res.state == slam.TRACKING
    # a black image loses every feature → LOST after lost_frames, then re-initialised
    black = np.zeros((240, 320), np.uint8)
    states = [v.feed_frame(8 / 30 + k / 30, black).state for k in range(v.cfg.lost_frames)]
    assert states[-1] == slam.LOST and slam.LOST not in states[:-1]


def test_cartesian_conversion_runs():
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5)
    scene = BoxScene(cam)
    # a slow, smooth motion seen in noise-free renders: the thesis' motion and pixel noise,
    # so that the depths converge within the 75 frames
    cfg = slam.VslamConfig(cartesian_conversion=True, linearity_threshold=0.5, sigma_a=1.0,
                           init_v_std=0.05, pixel_var=0.25)
    v = slam.Vslam(cam, cfg)
    for k in range(75):
        # translate sideways so that depths become observable
        R_wc, _ = camera_pose(quat.IDENTITY)
        C = np.array([0.0, 0.15 * np.sin(k / 15), 0.05 * np.sin(k / 11)])
        res = v.feed_frame(k / 30, scene.render(R_wc, C, 1.0))
        assert res.state != slam.LOST
    assert any(f.kind == 1 for f in v.feats)
    n = 13 + sum(f.dim for f in v.feats)
    assert v.x.size == n and v.P.shape == (n, n)
    assert quat.angle_between(v.attitude(), quat.IDENTITY) < np.radians(1.5)


@pytest.mark.skipif(not os.path.isdir(DESK), reason='monoslam_desk data not present')
def test_real_frames_monoslam_desk():
    cal = load_calibration(os.path.join(DESK, 'camera.yaml'))
    import cv2
    v = slam.Vslam(cal.model())
    files = sorted(glob.glob(os.path.join(DESK, 'frames', '*.png')))[:150]
    states, matched, pred = [], [], []
    for k, fn in enumerate(files):
        res = v.feed_frame(k / 30.0, cv2.imread(fn, cv2.IMREAD_GRAYSCALE))
        states.append(res.state)
        matched.append(res.features_matched)
        pred.append(res.features_predicted)
    states = np.asarray(states)
    assert np.count_nonzero(states == slam.LOST) <= 2
    assert np.median(matched) >= 8
    assert np.sum(matched) / max(1, np.sum(pred)) > 0.8


def test_quad_sim_gimbal_accuracy():
    """quad_sim's room camera (blur, noise, distortion), gimbal ±20°: attitude vs truth."""
    qs_cam = pytest.importorskip('quad_sim.camera')
    params = qs_cam.CameraParams(rate_hz=30.0, dist=(-0.12, 0.03, 0.0, 0.0, 0.0))
    cam = qs_cam.Camera(params, qs_cam.Room(seed=4), seed=4)
    info = cam.camera_info()
    model = CameraModel.from_camera_info(info['width'], info['height'], info['k'], info['d'])
    v = slam.Vslam(model)

    def q_body(t):
        return quat.from_euler_rpy(np.radians(18) * np.sin(2 * np.pi * 0.25 * t),
                                   np.radians(15) * np.sin(2 * np.pi * 0.2 * t + 0.7),
                                   np.radians(40) * np.sin(2 * np.pi * 0.1 * t))
    errs, nees = [], []
    rate = 30.0
    for k in range(int(5.0 * rate)):
        t = k / rate
        poses = [cam.camera_pose((0.0, 0.0, 1.2), q_body(t + s))      # w-first
                 for s in (-0.004, 0.0, 0.004)]
        img = cam.render(poses)
        q_true = q_body(t)
        if k == 0:
            v.align(q_true)
        res = v.feed_frame(t, img)
        assert res.state != slam.LOST
        e = np.degrees(quat.to_euler_rpy(res.q_map_body) - quat.to_euler_rpy(q_true))
        errs.append((e + 180.0) % 360.0 - 180.0)
        ev = quat.to_rotvec(quat.mul(q_true, quat.conj(res.q_map_body)))
        nees.append(float(ev @ np.linalg.solve(res.cov6[3:, 3:] + 1e-15 * np.eye(3), ev)))
    rms = np.sqrt(np.mean(np.asarray(errs) ** 2, axis=0))
    assert np.all(rms <= [0.3, 0.3, 0.5]), rms
    assert np.mean(nees) < 8.0


def test_failed_updates_and_warps_are_counted(monkeypatch):
    """The silent paths: an innovation covariance that is not positive definite skips the
    update (state untouched) and a failed patch warp falls back to the unwarped patch; both
    are counted and reported in every FrameResult (→ /vslam/status)."""
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5, [-0.15, 0.03, 0, 0, 0])
    scene = BoxScene(cam)
    v = slam.Vslam(cam)
    v.align(gimbal_attitude(0.0))

    def frame(k):
        R_wc, C = camera_pose(gimbal_attitude(k / 30.0))
        return v.feed_frame(k / 30.0, scene.render(R_wc, C, 2.0))
    for k in range(10):
        res = frame(k)
    assert res.state == slam.TRACKING and res.update_failures == 0
    # forced: S = H P Hᵀ + R negative definite
    uv, valid, Hc, Hf = v.predict_measurements()
    feats = v.feats[:3]
    x0, P0 = v.x.copy(), v.P.copy()
    v.P = -1e6 * np.eye(v.x.size)
    assert v.ekf_update(feats, uv[:3] + 1.0, uv[:3], Hc[:3], Hf[:3]) is False
    assert v.update_failures == 1 and np.array_equal(v.x, x0)
    v.P = P0
    # forced: every warp fails (as for a singular local affine map)
    monkeypatch.setattr(slam.matching, 'warp_patch', lambda big, A, half: None)
    n_warp = 0
    for k in range(10, 40):
        res = frame(k)
        n_warp = res.warp_failures
        assert res.update_failures == 1
    assert n_warp > 0 and n_warp == v.warp_failures
    assert res.state == slam.TRACKING            # searched with the unwarped patches


@pytest.mark.parametrize('retry, min_visible, expected', [
    (3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]),     # a fruitless top-up waits 3 frames
    (0, 3, [1] * 12),                                 # 0: every frame, as the thesis filter
    (3, 100, [1] * 12),                               # too few visible: every frame anyway
])
def test_topup_waits_after_finding_nothing(monkeypatch, retry, min_visible, expected):
    """A map that is not full is topped up every frame until a top-up finds no usable corner
    while enough features are visible: then the next topup_retry_frames frames skip it."""
    cam = CameraModel(320, 240, 250.0, 250.0, 159.5, 119.5)
    scene = BoxScene(cam)
    v = slam.Vslam(cam, slam.VslamConfig(max_features=40, min_visible=min_visible,
                                         topup_retry_frames=retry))
    v.align(gimbal_attitude(0.0))
    R_wc, C = camera_pose(gimbal_attitude(0.0))
    image = scene.render(R_wc, C, 2.0)
    for k in range(5):
        res = v.feed_frame(k / 30.0, image)
    assert res.state == slam.TRACKING and 3 <= res.features_in_map < 40
    calls = []
    add = v._add_features

    def counted(*args):
        calls.append(len(calls))
        return add(*args)
    monkeypatch.setattr(v, '_add_features', counted)
    monkeypatch.setattr(v, '_good_candidate', lambda image, uv: False)   # nothing usable
    attempts = []
    for k in range(5, 17):
        n = len(calls)
        res = v.feed_frame(k / 30.0, image)
        attempts.append(len(calls) - n)
        assert res.state == slam.TRACKING and res.features_added == 0
    assert attempts == expected
