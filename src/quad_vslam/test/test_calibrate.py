"""calibrate: chessboard camera calibration, on real views (OpenCV's 9x6 sample boards, two
cameras, ../shared/data/opencv_chessboard_stereo) and on boards rendered through a known
camera (exact truth); bad input gets one clear error."""
import os

import cv2
import numpy as np
import pytest
from quad_common import camera_calibration as cc
from quad_vslam import calibrate as cal
from quad_vslam.camera_model import CameraModel

DATA = os.path.join(os.path.dirname(__file__), '..', '..', '..', '..', 'shared', 'data',
                    'opencv_chessboard_stereo')
BOARD = (9, 6)


def _real(side, tmp_path):
    folder = tmp_path / side
    folder.mkdir()
    for f in sorted(os.listdir(DATA)):
        if f.startswith(side) and f.endswith('.jpg'):
            (folder / f).write_bytes(open(os.path.join(DATA, f), 'rb').read())
    return folder


@pytest.mark.parametrize('side', ['left', 'right'])
def test_real_chessboard_views_of_both_cameras(side, tmp_path, capsys):
    if not os.path.isdir(DATA):
        pytest.skip('no shared chessboard data')
    out = tmp_path / f'{side}.yaml'
    assert cal.main([str(_real(side, tmp_path)), '--board', '9x6', '--square', '0.025',
                     '-o', str(out), '--name', side]) == 0
    text = capsys.readouterr().out
    print(text)
    c = cc.load(str(out))                  # the format camera_node / vslam_node read
    assert (c.width, c.height, c.camera_name) == (640, 480, side)
    K = c.K
    # one 640x480 camera with a strong barrel lens: plausible figures, a sub-pixel fit
    assert 500 < K[0, 0] < 560 and abs(K[0, 0] - K[1, 1]) < 0.01 * K[0, 0]
    assert 300 < K[0, 2] < 360 and 200 < K[1, 2] < 280
    assert c.D[0] < -0.2                   # barrel
    rms = float(text.split('reprojection RMS ')[1].split(' px')[0])
    assert rms < 0.3, text
    assert 'per view [px]: ' in text and 'coverage: ' in text


def render_board(K, D, size, rvec, tvec, square, board=BOARD, ss=2):
    """A mono8 image of a chessboard (board inner corners, squares of `square`) at pose
    (rvec, tvec) (camera <- board) through the project's camera model (pinhole + plumb_bob
    K, D): each pixel's ray (the model's Newton inverse of the distortion) meets the board
    plane; ss x ss samples per pixel."""
    w, h = size
    u, v = np.meshgrid((np.arange(w * ss) + 0.5) / ss - 0.5, (np.arange(h * ss) + 0.5) / ss - 0.5)
    model = CameraModel.from_camera_info(w, h, np.ravel(K), D)
    xy = model.undistort(np.stack([u.ravel(), v.ravel()], axis=1))
    rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
    R = cv2.Rodrigues(np.asarray(rvec, float))[0]
    t = np.asarray(tvec, float).ravel()
    n = R[:, 2]
    lam = (n @ t) / (rays @ n)
    pb = (lam[:, None] * rays - t) @ R              # board coordinates
    i, j = np.floor(pb[:, 0] / square) + 1, np.floor(pb[:, 1] / square) + 1
    inside = (i >= 0) & (i <= board[0]) & (j >= 0) & (j <= board[1]) & (lam > 0)
    img = np.where(inside & ((i + j) % 2 == 1), 30.0, 225.0)
    img = img.reshape(h, ss, w, ss).mean(axis=(1, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def _poses(rng, n):
    poses = []
    for k in range(n):
        tilt = np.radians([rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-20, 20)])
        R = cv2.Rodrigues(tilt)[0]
        centre = np.array([rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08),
                           rng.uniform(0.45, 0.75)])
        mid = np.array([(BOARD[0] - 1) / 2, (BOARD[1] - 1) / 2, 0.0]) * 0.03
        poses.append((cv2.Rodrigues(R)[0].ravel(), centre - R @ mid))
    return poses


def test_rendered_boards_give_back_the_camera_they_were_rendered_with():
    K = np.array([[520.0, 0.0, 331.0], [0.0, 518.0, 242.0], [0.0, 0.0, 1.0]])
    D = np.array([-0.25, 0.07, 0.0008, -0.0005, 0.0])
    size = (640, 480)
    rng = np.random.default_rng(4)
    images = [(f'r{k}', render_board(K, D, size, r, t, 0.03))
              for k, (r, t) in enumerate(_poses(rng, 14))]
    views, missed = cal.views_of_images(images, BOARD)
    assert len(views) >= 12, missed
    res = cal.calibrate(views, BOARD, 0.03)
    c = res.calibration
    assert res.rms < 0.2        # corner detection on a 2x2-supersampled hard-edged rendering
    np.testing.assert_allclose([c.K[0, 0], c.K[1, 1]], [520.0, 518.0], rtol=3e-3)
    np.testing.assert_allclose([c.K[0, 2], c.K[1, 2]], [331.0, 242.0], atol=1.5)   # 1.1 px
    # the lens where the views saw the board: each pixel's ray through the fitted model against
    # the true one, up to the one small rotation that a principal point error trades with
    lo = np.min([v.corners.min(axis=0) for v in res.views], axis=0)
    hi = np.max([v.corners.max(axis=0) for v in res.views], axis=0)
    u, v = np.meshgrid(np.linspace(lo[0], hi[0], 9), np.linspace(lo[1], hi[1], 7))
    grid = np.stack([u.ravel(), v.ravel()], axis=1)
    rays = []
    for Km, Dm in ((K, D), (c.K, c.D)):
        xy = CameraModel.from_camera_info(640, 480, np.ravel(Km), Dm).undistort(grid)
        r = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        rays.append(r / np.linalg.norm(r, axis=1, keepdims=True))
    uu, _, vt = np.linalg.svd(rays[0].T @ rays[1])
    R = uu @ np.diag([1.0, 1.0, np.linalg.det(uu @ vt)]) @ vt
    angle = np.arccos(np.clip(np.sum(rays[0] * (rays[1] @ R.T), axis=1), -1.0, 1.0))
    assert np.max(angle) * K[0, 0] < 0.4      # [px]; 0.26 here, 1.9 with k1 10 % off
    cov = cal.coverage(res)
    assert cov['cells'] > 0.5 and cov['tilt_x'][1] - cov['tilt_x'][0] > 20


def test_an_outlier_view_is_rejected_with_its_reason():
    K = np.array([[520.0, 0.0, 320.0], [0.0, 520.0, 240.0], [0.0, 0.0, 1.0]])
    D = np.zeros(5)
    rng = np.random.default_rng(7)
    images = [(f'r{k}', render_board(K, D, (640, 480), r, t, 0.03))
              for k, (r, t) in enumerate(_poses(rng, 9))]
    views, _ = cal.views_of_images(images, BOARD)
    bad = views[3]
    bad.corners = bad.corners + rng.normal(0, 3.0, bad.corners.shape)   # a blurred, moved view
    res = cal.calibrate(views, BOARD, 0.03)
    assert [name for name, _ in res.rejected] == [bad.name]
    assert '3x the median' in res.rejected[0][1]
    assert res.rms < 0.2


def test_bad_input_gets_one_clear_error(tmp_path, capsys):
    blank = tmp_path / 'blank'
    blank.mkdir()
    for k in range(3):
        cv2.imwrite(str(blank / f'{k}.png'), np.full((48, 64), 128, np.uint8))
    out = ['-o', str(tmp_path / 'x.yaml')]
    cases = {
        'no board': ([str(blank), '--board', '9x6', '--square', '0.02'],
                     'no 9x6 board found in any of the 3 images'),
        'board': ([str(blank), '--board', '9-6', '--square', '0.02'],
                  'give the inner corners as COLSxROWS'),
        'square': ([str(blank), '--board', '9x6', '--square', '-1'],
                   'a positive size in metres'),
        'missing': ([str(tmp_path / 'nothing'), '--board', '9x6', '--square', '0.02'],
                    'no such file, folder or device'),
    }
    for name, (argv, text) in cases.items():
        assert cal.main(argv + out) == 2, name
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and text in err, (name, err)
    (blank / 'broken.png').write_bytes(b'not an image')
    assert cal.main([str(blank), '--board', '9x6', '--square', '0.02', '-o',
                     str(tmp_path / 'x.yaml')]) == 2
    assert 'broken.png: not a readable image' in capsys.readouterr().err
    mixed = [('a', np.zeros((48, 64), np.uint8)), ('b', np.zeros((40, 64), np.uint8))]
    with pytest.raises(cal.CalibrationInputError, match='different sizes: a is 64x48, b is'):
        cal.views_of_images(mixed, BOARD)
    few = [cal.View(f'v{k}', np.zeros((54, 2)), (64, 48)) for k in range(cal.MIN_VIEWS - 1)]
    with pytest.raises(cal.CalibrationInputError, match='at least 6 needed'):
        cal.calibrate(few, BOARD, 0.02)
    assert not (tmp_path / 'x.yaml').exists()


def test_a_device_keeps_the_views_where_the_board_moved(monkeypatch):
    """A camera device (here a stand-in giving each real view twice): a frame whose board has
    not moved since the last kept view is not kept again, and --views ends the collection."""
    if not os.path.isdir(DATA):
        pytest.skip('no shared chessboard data')
    files = sorted(f for f in os.listdir(DATA) if f.startswith('left'))
    frames = [cv2.imread(os.path.join(DATA, f)) for f in files for _ in range(2)]

    class Device:
        is_device = True

        def read(self):
            return frames.pop(0) if frames else None

        def release(self):
            pass

    monkeypatch.setattr(cal.frame_source, 'open_source', lambda spec: Device())
    items = list(cal.images_of('/dev/video9', views_wanted=8, board=BOARD, log=lambda s: None))
    assert len(items) == 8 and all(len(it) == 3 for it in items)    # kept, corners found
    assert len({it[0] for it in items}) == 8
    assert all(int(it[0].split()[1]) % 2 == 1 for it in items)     # the first of each pair
    views, missed = cal.views_of_images(items, BOARD)
    assert len(views) == 8 and not missed
