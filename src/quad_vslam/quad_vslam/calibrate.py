"""Camera calibration from chessboard views (OpenCV; no ROS): the camera_calibration YAML that
camera_node and vslam_node read, without ROS's camera_calibration package.

    ros2 run quad_vslam calibrate SOURCE --board COLSxROWS --square SIZE -o camera.yaml
        [--model plumb_bob|rational_polynomial] [--every N] [--views N] [--max-view-error PX]

SOURCE: an image folder, a video file or a camera device (index or /dev/video*; frames where
the board is found are kept while it moves, until --views views or Ctrl-C). COLSxROWS are the
board's inner corners, SIZE a square's side [m]. Printed: the reprojection RMS, each view's
error, the views rejected and why, and how well the views cover the image and the tilt range,
with what to add.

The core: `detect(image, board)` finds the inner corners (sub-pixel), `calibrate(views, ...)`
fits K and the distortion (cv2.calibrateCamera) and rejects views whose error stands out
(above `max_view_error` or 3x the median, refitting without them), `coverage(result)` rates
the views. Bad input raises `CalibrationInputError` with one line: no board in any image, too
few views, images of different sizes, an unreadable file.
"""
import argparse
from dataclasses import dataclass, field
import math
import os
import sys

import cv2
import numpy as np
from quad_common import camera_calibration as cc

from . import frame_source

MIN_VIEWS = 6           # views with the board needed for a calibration
REJECT_FACTOR = 3.0     # a view whose error is this many times the median is rejected
GRID = (4, 3)           # image cells (columns, rows) the coverage is counted in
TILT_WANTED = 30.0      # board tilts to reach, both ways [deg]
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)


class CalibrationInputError(ValueError):
    """Input a calibration cannot be made from; the message is one line."""


@dataclass
class View:
    name: str
    corners: np.ndarray         # (N, 2) inner corners, row by row [px]
    size: tuple                 # (width, height) [px]


@dataclass
class Result:
    calibration: cc.CameraCalibration
    rms: float                  # reprojection RMS over the views kept [px]
    views: list                 # the views kept
    errors: list                # their reprojection RMS [px]
    rvecs: list                 # their board rotations (camera <- board)
    rejected: list = field(default_factory=list)    # (name, reason)


def parse_board(text):
    """'9x6' -> (9, 6) inner corners."""
    try:
        cols, rows = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise CalibrationInputError(f'board {text!r}: give the inner corners as COLSxROWS, '
                                    'e.g. 9x6') from None
    if cols < 2 or rows < 2:
        raise CalibrationInputError(f'board {text!r}: at least 2x2 inner corners')
    return cols, rows


def board_points(board, square):
    """The inner corners on the board plane (z = 0), row by row, as detect() orders them [m]."""
    cols, rows = board
    g = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    return np.hstack([g * float(square), np.zeros((len(g), 1), np.float32)])


def detect(image, board):
    """(N, 2) inner corners of the chessboard in a mono8 image (sub-pixel), or None."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(image, board, flags=flags)
    if not ok:
        return None
    corners = cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), SUBPIX)
    return corners.reshape(-1, 2)


def views_of_images(named_images, board):
    """Views of the board in (name, mono8 image) or (name, image, corners already found)
    items; (views, names without a board). Raises CalibrationInputError for images of
    different sizes."""
    views, missed, sizes = [], [], {}
    for name, image, *found in named_images:
        size = (image.shape[1], image.shape[0])
        sizes.setdefault(size, name)
        if len(sizes) > 1:
            (s0, n0), (s1, n1) = list(sizes.items())[:2]
            raise CalibrationInputError(f'images of different sizes: {n0} is {s0[0]}x{s0[1]}, '
                                        f'{n1} is {s1[0]}x{s1[1]}')
        corners = found[0] if found else detect(image, board)
        if corners is None:
            missed.append(name)
        else:
            views.append(View(name, corners, size))
    return views, missed


def _fit(views, board, square, model):
    obj = [board_points(board, square)] * len(views)
    img = [v.corners.reshape(-1, 1, 2).astype(np.float32) for v in views]
    flags = cv2.CALIB_RATIONAL_MODEL if model == 'rational_polynomial' else 0
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, views[0].size, None, None,
                                                  flags=flags)
    errors = []
    for o, i, r, t in zip(obj, img, rvecs, tvecs):
        p, _ = cv2.projectPoints(o, r, t, K, D)
        errors.append(float(np.sqrt(np.mean(np.sum((p - i).reshape(-1, 2) ** 2, axis=1)))))
    return float(rms), K, D.ravel(), rvecs, errors


def calibrate(views, board, square, model='plumb_bob', max_view_error=None, name='camera'):
    """Fit the views; views whose error is above max_view_error [px] or REJECT_FACTOR times
    the median are rejected and the fit made again without them."""
    if model not in cc.MODELS:
        raise CalibrationInputError(f'distortion model {model!r}: {" or ".join(cc.MODELS)}')
    views = list(views)
    rejected = []
    while True:
        if len(views) < MIN_VIEWS:
            raise CalibrationInputError(f'{len(views)} views with the board, at least '
                                        f'{MIN_VIEWS} needed (different positions and tilts)')
        rms, K, D, rvecs, errors = _fit(views, board, square, model)
        med = float(np.median(errors))
        limit = REJECT_FACTOR * med
        if max_view_error is not None:
            limit = min(limit, max_view_error)
        worst = int(np.argmax(errors))
        if errors[worst] <= limit or len(views) == MIN_VIEWS:
            break
        reason = (f'error {errors[worst]:.2f} px > {limit:.2f} px ('
                  + (f'max {max_view_error:g} px' if max_view_error is not None
                     and limit == max_view_error else f'{REJECT_FACTOR:g}x the median') + ')')
        rejected.append((views[worst].name, reason))
        del views[worst]
    n = cc.MODELS[model]
    D = np.concatenate([D, np.zeros(max(0, n - len(D)))])[:n]
    w, h = views[0].size
    cal = cc.CameraCalibration(w, h, K, D, model, camera_name=name)
    return Result(cal, rms, views, errors, list(rvecs), rejected)


def coverage(result):
    """How the kept views cover the image and the tilt range: {'cells': fraction of GRID cells
    with corners, 'empty_cells': names of the empty ones, 'tilt_x', 'tilt_y': (min, max) board
    tilt about the camera's x / y axes [deg], 'scale': (min, max) board width / image width},
    and 'advice': what to add."""
    w, h = result.calibration.width, result.calibration.height
    cols, rows = GRID
    hit = np.zeros((rows, cols), bool)
    scale = []
    for v in result.views:
        c = np.clip((v.corners[:, 0] * cols / w).astype(int), 0, cols - 1)
        r = np.clip((v.corners[:, 1] * rows / h).astype(int), 0, rows - 1)
        hit[r, c] = True
        scale.append(float(np.ptp(v.corners[:, 0]) / w))
    tx, ty = [], []
    for rv in result.rvecs:
        n = cv2.Rodrigues(rv)[0][:, 2]      # board normal in the camera
        tx.append(math.degrees(math.atan2(n[1], n[2])))
        ty.append(math.degrees(math.atan2(n[0], n[2])))
    names_r = ('top', 'middle', 'bottom') if rows == 3 else [f'row {i}' for i in range(rows)]
    empty = [f'{names_r[r]} {"left" if c < cols / 2 else "right"} ({c + 1}/{cols})'
             for r in range(rows) for c in range(cols) if not hit[r, c]]
    out = {'cells': float(hit.mean()), 'empty_cells': empty,
           'tilt_x': (min(tx), max(tx)), 'tilt_y': (min(ty), max(ty)),
           'scale': (min(scale), max(scale))}
    advice = []
    if empty:
        advice.append('views with the board in the empty image cells: ' + ', '.join(empty))
    for axis, (lo, hi) in (('x (top/bottom towards the camera)', out['tilt_x']),
                           ('y (left/right towards the camera)', out['tilt_y'])):
        if hi - lo < TILT_WANTED:
            advice.append(f'more tilt about {axis}: {lo:+.0f}..{hi:+.0f} deg seen, '
                          f'reach about +-{TILT_WANTED / 2 + 5:.0f} deg')
    if out['scale'][1] < 0.5:
        advice.append('closer views: the board covers at most '
                      f'{100 * out["scale"][1]:.0f} % of the image width')
    out['advice'] = advice
    return out


# -- sources ---------------------------------------------------------------------------------
def _folder_images(path):
    files = sorted(os.path.join(path, f) for f in os.listdir(path)
                   if f.lower().endswith(frame_source.IMAGE_EXTENSIONS))
    if not files:
        exts = ', '.join(frame_source.IMAGE_EXTENSIONS)
        raise CalibrationInputError(f'{path}: no images ({exts})')
    for f in files:
        image = cv2.imread(f, cv2.IMREAD_UNCHANGED)
        if image is None:
            raise CalibrationInputError(f'{f}: not a readable image')
        yield os.path.basename(f), frame_source.to_mono8(image)


def _stream_images(spec, every, views_wanted, board, log):
    """Frames of a video file or device; from a device only frames where the board moved,
    with their corners."""
    try:
        src = frame_source.open_source(spec)
    except frame_source.SourceError as e:
        raise CalibrationInputError(f'{spec}: {e}') from None
    k, kept, last = 0, 0, None
    try:
        while kept < views_wanted:
            try:
                frame = src.read()
            except frame_source.SourceError:
                break
            if frame is None:
                break
            k += 1
            if (k - 1) % every:
                continue
            image = frame_source.to_mono8(frame)
            if src.is_device:
                corners = detect(image, board)
                if corners is None or (last is not None and np.median(
                        np.linalg.norm(corners - last, axis=1)) < 0.05 * image.shape[1]):
                    continue
                last = corners
                kept += 1
                log(f'view {kept}/{views_wanted}')
                yield f'frame {k}', image, corners
            else:
                yield f'frame {k}', image
    except KeyboardInterrupt:
        pass
    finally:
        src.release()


def images_of(source, every=1, views_wanted=40, board=(9, 6), log=print):
    if os.path.isdir(source):
        return _folder_images(source)
    if not os.path.exists(source) and not source.isdigit() and not source.startswith('/dev/'):
        raise CalibrationInputError(f'{source}: no such file, folder or device')
    return _stream_images(source, max(1, every), views_wanted, board, log)


# -- command line ----------------------------------------------------------------------------
def report(result, cov, missed):
    cal = result.calibration
    K, D = cal.K, cal.D
    lines = [f'calibration of {len(result.views)} views ({cal.width}x{cal.height}, '
             f'{cal.distortion_model}): reprojection RMS {result.rms:.3f} px',
             f'  fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f} px',
             '  distortion ' + ' '.join(f'{v:+.5f}' for v in D),
             'per view [px]: ' + ', '.join(f'{v.name} {e:.2f}'
                                           for v, e in zip(result.views, result.errors))]
    for name, reason in result.rejected:
        lines.append(f'rejected {name}: {reason}')
    if missed:
        lines.append(f'no board found in {len(missed)}: ' + ', '.join(missed))
    lines.append(f'coverage: {100 * cov["cells"]:.0f} % of the image cells, tilt about x '
                 f'{cov["tilt_x"][0]:+.0f}..{cov["tilt_x"][1]:+.0f} deg, about y '
                 f'{cov["tilt_y"][0]:+.0f}..{cov["tilt_y"][1]:+.0f} deg, board width '
                 f'{100 * cov["scale"][0]:.0f}-{100 * cov["scale"][1]:.0f} % of the image')
    lines += ['to add: ' + a for a in cov['advice']] or ['coverage: good']
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog='calibrate', description=__doc__.split('\n')[0])
    ap.add_argument('source', help='image folder, video file or camera device')
    ap.add_argument('--board', required=True, help='inner corners COLSxROWS, e.g. 9x6')
    ap.add_argument('--square', required=True, type=float, help='square side [m]')
    ap.add_argument('-o', '--output', required=True, help='camera_calibration YAML to write')
    ap.add_argument('--model', default='plumb_bob', choices=sorted(cc.MODELS))
    ap.add_argument('--every', type=int, default=1, help='video: use every Nth frame')
    ap.add_argument('--views', type=int, default=40, help='device: views to collect')
    ap.add_argument('--max-view-error', type=float, default=None,
                    help='reject views above this reprojection RMS [px]')
    ap.add_argument('--name', default='camera', help='camera_name in the YAML')
    args = ap.parse_args(argv)
    try:
        if not args.square > 0:
            raise CalibrationInputError(f'--square {args.square}: a positive size in metres')
        board = parse_board(args.board)
        images = images_of(args.source, args.every, args.views, board,
                           log=lambda s: print(s, file=sys.stderr))
        views, missed = views_of_images(images, board)
        if not views:
            raise CalibrationInputError(f'no {board[0]}x{board[1]} board found in any of the '
                                        f'{len(missed)} images of {args.source} (inner corners: '
                                        'a board of 10x7 squares has 9x6)')
        result = calibrate(views, board, args.square, args.model, args.max_view_error,
                           args.name)
        text = cc.dump(result.calibration)
    except (CalibrationInputError, cc.CalibrationError, frame_source.SourceError) as e:
        print(f'calibrate: {e}', file=sys.stderr)
        return 2
    print(report(result, coverage(result), missed))
    with open(args.output, 'w') as f:
        f.write(text)
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
