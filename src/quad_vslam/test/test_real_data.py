"""The filter's default configuration on real images, against truth.

- EuRoC V1_01 cam0 (a real MAV's 752×480 distorted frames, motion-capture truth);
- real frames warped by known camera rotations (quad_sim.rotation_sequence: exact truth);
- the MonoSLAM desk sequence (1000 real hand-held frames, no truth: no LOST);
- the repeated-texture mechanisms (ambiguous matches, non-distinctive features) on their own.

The shared data lives in ../shared/data beside the workspace; tests skip without it.
"""
import glob
import os

import cv2
import numpy as np
import pytest
from quad_vslam import camera_model
from quad_vslam import gyro_slam
from quad_vslam import matching
from quad_vslam import quaternion as quat
from quad_vslam import slam
from quad_vslam.calibration import load_calibration
from scipy.spatial.transform import Rotation, Slerp

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
DATA = os.path.join(os.path.dirname(ROOT), 'shared', 'data')
EUROC = os.path.join(DATA, 'euroc_v101_micro', 'mav0')
DESK = os.path.join(DATA, 'monoslam_desk')
# EuRoC's IMU (= body) frame has +x up; base_link FLU: F = z_imu, L = -y_imu, U = x_imu
R_FLU_IMU = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])

needs_euroc = pytest.mark.skipif(not os.path.isdir(EUROC), reason='EuRoC data not present')
needs_desk = pytest.mark.skipif(not os.path.isdir(DESK), reason='monoslam_desk not present')


def _rot(q_wxyz):
    return Rotation.from_quat([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])


def _euroc():
    import yaml
    with open(os.path.join(EUROC, 'cam0', 'sensor.yaml')) as f:
        s = yaml.safe_load(f.read().replace('%YAML:1.0', ''))
    fu, fv, cu, cv = s['intrinsics']
    cam = camera_model.CameraModel(752, 480, fu, fv, cu, cv, s['distortion_coefficients'])
    R_imu_cam = np.array(s['T_BS']['data'], float).reshape(4, 4)[:3, :3]
    files = sorted(glob.glob(os.path.join(EUROC, 'cam0', 'data', '*.png')))
    t = np.array([int(os.path.basename(f)[:-4]) for f in files]) * 1e-9
    imgs = [cv2.imread(f, cv2.IMREAD_GRAYSCALE) for f in files]
    gt = np.loadtxt(os.path.join(EUROC, 'state_groundtruth_estimate0', 'V101_gt_tum.txt'))
    truth = Slerp(gt[:, 0], Rotation.from_quat(gt[:, 4:8]))(t) * \
        Rotation.from_matrix(R_FLU_IMU.T)
    return cam, quat.from_rotation(R_FLU_IMU @ R_imu_cam), t, imgs, truth


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


@needs_euroc
def test_euroc_hover_attitude_against_motion_capture():
    """The default filter on the real MAV: error of the rotation since the first frame,
    against motion capture, from 0.5 s on. The camera turns 0.12° RMS; a 300-track
    rotation fit of the images themselves scores 0.185° against this truth (the truth's own
    floor here); the previous default scored 0.85° (max 1.67°), with coarse-to-fine 12°."""
    cam, q_body_cam, t, imgs, truth = _euroc()
    v = slam.Vslam(cam, slam.VslamConfig(q_body_cam=q_body_cam))
    est = []
    for tk, im in zip(t, imgs):
        r = v.feed_frame(tk, im)
        assert r.state != slam.LOST
        est.append(_rot(r.q_map_body))
    est = Rotation.concatenate(est)
    err = np.degrees(((est[0].inv() * est).inv() * (truth[0].inv() * truth)).magnitude())
    late = t - t[0] >= 0.5
    assert _rms(err[late]) < 0.25, _rms(err[late])
    assert err[late].max() < 0.5


@needs_euroc
def test_euroc_gyro_model_with_the_real_imu():
    """The gyro-aided model on the ADIS16448, whose gyro starts 4.5 °/s off on one axis:
    the bias prior (init_bias_std) must admit it, or the filter trusts a biased gyro."""
    cam, q_body_cam, t, imgs, truth = _euroc()
    imu = np.loadtxt(os.path.join(EUROC, 'imu0', 'data.csv'), delimiter=',')
    ti = imu[:, 0] * 1e-9
    gyro = imu[:, 1:4] @ R_FLU_IMU.T
    v = gyro_slam.GyroVslam(cam, slam.VslamConfig(q_body_cam=q_body_cam),
                            gyro_slam.GyroConfig(ransac=False, coarse_to_fine=False))
    est = []
    k = 0
    for tk, im in zip(t, imgs):
        while k < len(ti) and ti[k] <= tk:
            v.add_imu(ti[k], gyro[k])
            k += 1
        est.append(_rot(v.feed_frame(tk, im).q_map_body))
    est = Rotation.concatenate(est)
    err = np.degrees(((est[0].inv() * est).inv() * (truth[0].inv() * truth)).magnitude())
    late = t - t[0] >= 0.5
    assert _rms(err[late]) < 0.3, _rms(err[late])
    bias = v.gyro_bias_body()
    assert abs(np.degrees(bias[0]) - 4.5) < 1.5, np.degrees(bias)


def _sequence(size, profile, duration=4.0):
    rs = pytest.importorskip('quad_sim.rotation_sequence')
    img, K, D = rs.load_euroc_cam0(os.path.join(EUROC, '..'))
    seq = rs.RotationSequence(img, K, D, profile=profile, duration=duration, fps=30.0,
                              size=size, distortion='keep', noise_std=2.0, seed=3)
    c = seq.camera
    cam = camera_model.CameraModel.from_camera_info(c.width, c.height, np.ravel(c.K), c.D)
    return seq, cam


@needs_euroc
@pytest.mark.parametrize('size,profile', [(None, 'hand'), ((640, 480), 'hand'),
                                          (None, 'fast')])
def test_real_image_rotation_sequences(size, profile):
    """A real EuRoC frame warped by known rotations (thesis-like hand motion, ±4–9°, and
    the 60 °/s profile), 752×480 and a 640×480 crop, lens distortion kept, noise 2 DN.
    Civera et al.'s 1-point RANSAC EKF gets 0.15° RMS on such a sequence; the previous
    default got 4.7° (4–5° in the first 1.5 s of motion)."""
    seq, cam = _sequence(size, profile)
    v = slam.Vslam(cam, slam.VslamConfig())
    err = []
    for t, image, R in seq.frames():
        r = v.feed_frame(t + 1.0, image)
        assert r.state != slam.LOST
        if t >= 0.5:
            err.append(np.degrees((_rot(r.q_map_body).inv()
                                   * Rotation.from_matrix(R)).magnitude()))
    assert _rms(err) < 0.1, _rms(err)


@needs_euroc
@pytest.mark.parametrize('image_rotation', [False, True])
def test_motion_beyond_the_search_regions_is_followed_or_lost_never_wrong(image_rotation):
    """A yaw swing that starts at 200 °/s from rest. The constant-velocity prediction alone
    (image_rotation off) misses every feature: the filter must report LOST (so vslam_node
    re-initialises on the IMU attitude), not re-seed its map at the unverified attitude and
    report TRACKING with a 20° error. With the whole-image rotation measured before the
    search (the default) the prediction follows the swing: TRACKING throughout, within 4°
    (2.6° measured at the swing's fastest, 6.7° between frames)."""
    rs = pytest.importorskip('quad_sim.rotation_sequence')
    img, K, D = rs.load_euroc_cam0(os.path.join(EUROC, '..'))
    amp, w = np.radians(30.0), np.radians(200.0) / np.radians(30.0)

    def swing(t):
        s = np.clip(np.asarray(t, float) - 1.0, 0.0, 2 * np.pi / w)
        yaw = amp * np.sin(w * s)
        return np.zeros_like(yaw), 0.3 * yaw, yaw

    seq = rs.RotationSequence(img, K, D, profile=swing, duration=3.0, fps=30.0,
                              noise_std=2.0, seed=1)
    c = seq.camera
    cam = camera_model.CameraModel.from_camera_info(c.width, c.height, np.ravel(c.K), c.D)
    v = slam.Vslam(cam, slam.VslamConfig(image_rotation=image_rotation))
    states, errs = [], []
    for t, image, R in seq.frames():
        r = v.feed_frame(t + 1.0, image)
        states.append(r.state)
        err = np.degrees((_rot(r.q_map_body).inv() * Rotation.from_matrix(R)).magnitude())
        assert not (r.state == slam.TRACKING and r.features_matched and err > 5.0
                    and slam.LOST not in states), f'tracking {err:.1f} deg off before LOST'
        errs.append(err)
    if image_rotation:
        assert states[-1] == slam.TRACKING and slam.LOST not in states
        assert max(errs) < 4.0, max(errs)
    else:
        assert slam.LOST in states


@needs_desk
def test_desk_sequence_tracks_through_without_lost():
    """All 1000 real hand-held frames: no LOST, features matched on almost every frame
    (the previous default lost the map at frame 944, matching 7.2 features a frame)."""
    cal = load_calibration(os.path.join(DESK, 'camera.yaml'))
    v = slam.Vslam(cal.model(), slam.VslamConfig())
    files = sorted(glob.glob(os.path.join(DESK, 'frames', '*.png')))
    assert len(files) == 1000
    matched = []
    for k, f in enumerate(files):
        r = v.feed_frame(k / 30.0, cv2.imread(f, cv2.IMREAD_GRAYSCALE))
        assert r.state != slam.LOST, f'LOST at frame {k}'
        matched.append(r.features_matched)
    matched = np.array(matched)
    assert np.count_nonzero(matched == 0) <= 5
    assert matched.mean() > 10.0, matched.mean()


def _checkerboard(period=16, size=(240, 320)):
    y, x = np.mgrid[:size[0], :size[1]]
    img = (((x // (period // 2)) + (y // (period // 2))) % 2 * 160 + 40).astype(np.uint8)
    return cv2.GaussianBlur(img, (3, 3), 0.8)


def test_ambiguous_match_on_repeated_texture_is_rejected():
    img = _checkerboard()
    uv = np.array([160.0, 120.0])
    tpl = matching.extract_patch(img, uv, 10)
    S = np.eye(2) * 15.0 ** 2       # ellipse wide enough to hold several periods
    assert matching.search(img, tpl, uv + 3.0, S, unique_margin=0.0) is not None
    assert matching.search(img, tpl, uv + 3.0, S, unique_margin=0.1) is None
    # a unique blob is still found, to sub-pixel precision
    blob = np.full((240, 320), 60, np.uint8)
    cv2.circle(blob, (160, 120), 6, 220, -1)
    blob = cv2.GaussianBlur(blob, (7, 7), 2.0)
    m = matching.search(blob, matching.extract_patch(blob, uv, 10), uv + 3.0, S,
                        unique_margin=0.1)
    assert m is not None and np.abs(m.uv - uv).max() < 0.2


def test_features_are_chosen_off_repeated_texture():
    img = _checkerboard()
    uv = np.array([160.0, 120.0])
    assert not matching.distinctive(img, uv, matching.extract_patch(img, uv, 10), 30, 0.8)
    blob = np.full((240, 320), 60, np.uint8)
    cv2.circle(blob, (160, 120), 6, 220, -1)
    assert matching.distinctive(blob, uv, matching.extract_patch(blob, uv, 10), 30, 0.8)
    # the filter on a checkerboard with one distinct mark adds only the mark
    scene = img.copy()
    cv2.circle(scene, (60, 60), 7, 255, -1)
    cam = camera_model.CameraModel(320, 240, 300.0, 300.0, 160.0, 120.0)
    v = slam.Vslam(cam, slam.VslamConfig())
    r = v.feed_frame(0.0, scene, debug=True)
    assert r.features_added >= 1
    assert np.all(np.linalg.norm(r.debug.uv_new - [60.0, 60.0], axis=1) < 12.0), \
        r.debug.uv_new
