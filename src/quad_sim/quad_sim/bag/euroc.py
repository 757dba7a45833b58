"""EuRoC / ASL dataset folders read into numpy, and their conversion to the contract's frames.

No rclpy here (bag_import writes the messages with rosbags). Layout read (EuRoC ASL format)::

    ROOT/mav0/cam0/sensor.yaml         pinhole intrinsics, radial-tangential distortion, T_BS
    ROOT/mav0/cam0/data.csv            ns, file name (optional: else data/*.png, name = ns)
    ROOT/mav0/cam0/data/<ns>.png       mono8 images (loaded lazily)
    ROOT/mav0/imu0/data.csv            ns, gyro x y z [rad/s], accel x y z [m/s²] (IMU frame)
    ROOT/mav0/state_groundtruth_estimate0/data.csv   ASL: ns, p x y z, q w x y z, ...
    ROOT/mav0/state_groundtruth_estimate0/*.txt      TUM: t[s] x y z qx qy qz qw

Frames: the IMU frame is EuRoC's body frame (imu0 T_BS = identity); the truth is the pose of
that frame in the motion-capture world (z up: taken as the contract's ENU `map`). The contract's
FLU `base_link` is the IMU frame rotated by a fixed R_flu_imu (v_flu = R_flu_imu v_imu):
gyro/accel are rotated by it, the truth attitude becomes R_map_base = R_world_imu R_flu_imuᵀ,
and cam0's mounting in base_link is R_flu_cam = R_flu_imu R_imu_cam (R_imu_cam from T_BS).
Stamps stay integer nanoseconds of the dataset's clock throughout. Quaternions are w, x, y, z
(quad_common.rotations) once read: the ASL csv stores them so, a TUM file as qx qy qz qw.
"""
from dataclasses import dataclass
import decimal
import pathlib

import numpy as np
from quad_common import contract
from quad_common import rotations as rot
import yaml

from .common import BagError

# EuRoC's VI-Sensor IMU has +x up, +y right, +z forward (along cam0's optical axis), so
# FLU forward = z_imu, left = −y_imu, up = x_imu. Checked against the data by bag_import
# (accel at rest along +z_flu, cam0's optical axis along +x_flu) and by the unit tests.
R_FLU_IMU_EUROC = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
IMU_ROTATIONS = {'euroc': R_FLU_IMU_EUROC, 'identity': np.eye(3)}

# camera_optical (z forward, x right, y down) looking along base_link +x: the mount that
# sim_node's and vslam_node's camera_mount_rpy_deg rotate (R_body_cam = R(rpy) R_FORWARD).
R_BODY_CAM_FORWARD = np.array(contract.R_BODY_CAM_FORWARD)

TRUTH_DIR = 'state_groundtruth_estimate0'


class DatasetError(BagError):
    """A dataset folder or file that cannot be read; the message names the file."""


# -- data containers -----------------------------------------------------------------------
@dataclass
class CameraCalibration:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: np.ndarray      # k1 k2 p1 p2 [k3]
    T_BS: np.ndarray      # 4x4 camera (sensor) -> body (IMU)
    rate_hz: float = 0.0

    @property
    def K(self):
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def camera_info(self):
        """Fields of sensor_msgs/CameraInfo: plumb_bob D = k1 k2 p1 p2 k3, R = I, P = [K|0]."""
        d = [float(v) for v in self.dist] + [0.0] * (5 - len(self.dist))
        k = self.K
        p = np.hstack([k, np.zeros((3, 1))])
        return {'width': int(self.width), 'height': int(self.height),
                'distortion_model': 'plumb_bob', 'd': d,
                'k': [float(v) for v in k.ravel()],
                'r': [float(v) for v in np.eye(3).ravel()],
                'p': [float(v) for v in p.ravel()]}


@dataclass
class ImuData:
    ns: np.ndarray       # (N,) int64
    gyro: np.ndarray     # (N, 3) rad/s
    accel: np.ndarray    # (N, 3) m/s²
    path: pathlib.Path = None


@dataclass
class Truth:
    ns: np.ndarray       # (N,) int64
    p: np.ndarray        # (N, 3) m, position in the world
    q: np.ndarray        # (N, 4) w x y z, attitude of the IMU (body) frame in the world
    path: pathlib.Path = None
    fmt: str = ''


# -- reading -------------------------------------------------------------------------------
def _need_file(path, what):
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: missing ({what})')
    return path


def _read_lines(path):
    try:
        return pathlib.Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f'{path}: unreadable: {type(exc).__name__}') from None


def _rows(path, sep, min_cols, what):
    """(line number, fields) of the data lines of a text table (comments/blank skipped)."""
    rows = []
    for n, line in enumerate(_read_lines(path), 1):
        s = line.strip()
        if not s or s.startswith('#') or s.startswith('%'):
            continue
        fields = [f.strip() for f in (s.split(sep) if sep else s.split())]
        if len(fields) < min_cols or any(f == '' for f in fields[:min_cols]):
            raise DatasetError(f'{path}: line {n}: expected {min_cols} fields ({what}), got '
                               f'{len([f for f in fields if f])} (truncated file?)')
        rows.append((n, fields))
    if not rows:
        raise DatasetError(f'{path}: no data lines ({what})')
    return rows


def _int_ns(tok, path, n):
    try:
        return int(tok)
    except ValueError:
        raise DatasetError(f'{path}: line {n}: bad time stamp {tok!r} (integer ns)') from None


def _seconds_to_ns(tok, path, n):
    try:
        return int((decimal.Decimal(tok) * 1_000_000_000).to_integral_value())
    except (decimal.InvalidOperation, ValueError):
        raise DatasetError(f'{path}: line {n}: bad time stamp {tok!r} (seconds)') from None


def _floats(fields, path, n):
    try:
        vals = np.array([float(f) for f in fields])
    except ValueError:
        raise DatasetError(f'{path}: line {n}: not a number in {",".join(fields)!r}') from None
    if not np.all(np.isfinite(vals)):
        raise DatasetError(f'{path}: line {n}: non-finite value')
    return vals


def _check_increasing(ns, rows, path):
    bad = np.nonzero(np.diff(ns) <= 0)[0]
    if len(bad):
        n = rows[bad[0] + 1][0]
        raise DatasetError(f'{path}: line {n}: time stamp not after the previous one')


def read_imu(path):
    """ImuData of an ASL imu0/data.csv: ns, gyro x y z, accel x y z (IMU frame)."""
    path = _need_file(path, 'IMU csv: ns, gyro xyz, accel xyz')
    rows = _rows(path, ',', 7, 'ns, gyro xyz, accel xyz')
    ns = np.array([_int_ns(f[0], path, n) for n, f in rows], np.int64)
    vals = np.array([_floats(f[1:7], path, n) for n, f in rows])
    _check_increasing(ns, rows, path)
    return ImuData(ns, vals[:, 0:3], vals[:, 3:6], path)


def read_truth(path):
    """Truth of a TUM file (t[s] x y z qx qy qz qw, spaces) or an ASL csv (ns, p xyz,
    q w x y z, ...), told apart by the separator."""
    path = _need_file(path, 'ground truth: TUM txt or ASL csv')
    first = next((ln for ln in _read_lines(path)
                  if ln.strip() and not ln.lstrip().startswith('#')), '')
    if ',' in first:
        rows = _rows(path, ',', 8, 'ns, p xyz, q w x y z')
        ns = np.array([_int_ns(f[0], path, n) for n, f in rows], np.int64)
        vals = np.array([_floats(f[1:8], path, n) for n, f in rows])
        p, q = vals[:, 0:3], vals[:, 3:7]                # q w x y z, as stored
        fmt = 'asl'
    else:
        rows = _rows(path, None, 8, 't[s] x y z qx qy qz qw')
        ns = np.array([_seconds_to_ns(f[0], path, n) for n, f in rows], np.int64)
        vals = np.array([_floats(f[1:8], path, n) for n, f in rows])
        p, q = vals[:, 0:3], vals[:, [6, 3, 4, 5]]     # TUM qx qy qz qw -> w x y z
        fmt = 'tum'
    _check_increasing(ns, rows, path)
    norm = np.linalg.norm(q, axis=1)
    bad = np.nonzero(np.abs(norm - 1.0) > 0.01)[0]
    if len(bad):
        raise DatasetError(f'{path}: line {rows[bad[0]][0]}: quaternion norm {norm[bad[0]]:.3f}'
                           ' is not 1')
    return Truth(ns, p, q / norm[:, None], path, fmt)


def read_camera_yaml(path):
    """CameraCalibration of an ASL cam sensor.yaml (pinhole, radial-tangential)."""
    path = _need_file(path, 'camera calibration')
    text = '\n'.join(ln for ln in _read_lines(path) if not ln.startswith('%YAML'))
    try:
        y = yaml.safe_load(text)
        model = y.get('camera_model', 'pinhole')
        dmodel = y.get('distortion_model', 'radial-tangential')
        fu, fv, cu, cv = (float(v) for v in y['intrinsics'])
        w, h = (int(v) for v in y['resolution'])
        dist = np.array([float(v) for v in y.get('distortion_coefficients', [])])
        T = np.array([float(v) for v in y['T_BS']['data']]).reshape(4, 4)
        rate = float(y.get('rate_hz', 0.0))
    except DatasetError:
        raise
    except Exception as exc:
        raise DatasetError(f'{path}: not an ASL camera sensor.yaml '
                           f'({type(exc).__name__}: {exc})'.splitlines()[0]) from None
    if model != 'pinhole' or dmodel not in ('radial-tangential', 'radtan', 'plumb_bob'):
        raise DatasetError(f'{path}: camera model {model}/{dmodel} not supported '
                           '(pinhole radial-tangential = plumb_bob only)')
    if len(dist) not in (0, 4, 5):
        raise DatasetError(f'{path}: {len(dist)} distortion coefficients (4 or 5 expected)')
    check_rotation(T[:3, :3], f'{path}: T_BS')
    return CameraCalibration(w, h, fu, fv, cu, cv, dist, T, rate)


def read_image_index(cam_dir):
    """(ns int64 array, file paths) of a camera folder: data.csv, else data/<ns>.png."""
    cam_dir = pathlib.Path(cam_dir)
    data = cam_dir / 'data'
    csv = cam_dir / 'data.csv'
    if csv.is_file():
        rows = _rows(csv, ',', 2, 'ns, file name')
        ns = np.array([_int_ns(f[0], csv, n) for n, f in rows], np.int64)
        files = [data / f[1] for _, f in rows]
        _check_increasing(ns, rows, csv)
    else:
        if not data.is_dir():
            raise DatasetError(f'{data}: missing (camera images)')
        files = sorted(data.glob('*.png'), key=lambda f: f.stem)
        if not files:
            raise DatasetError(f'{data}: no .png images')
        try:
            ns = np.array([int(f.stem) for f in files], np.int64)
        except ValueError:
            raise DatasetError(f'{data}: image names are not ns time stamps') from None
        ns_order = np.argsort(ns)
        ns, files = ns[ns_order], [files[i] for i in ns_order]
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise DatasetError(f'{missing[0]}: missing (listed in {csv}; {len(missing)} missing)')
    return ns, files


def load_image(path, size=None):
    """(H, W) uint8 image of a mono8 png; DatasetError if unreadable or not size (w, h)."""
    import cv2
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f'{path}: unreadable image')
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        raise DatasetError(f'{path}: {img.dtype} image (mono8 expected)')
    if size is not None and (img.shape[1], img.shape[0]) != tuple(size):
        raise DatasetError(f'{path}: image {img.shape[1]}x{img.shape[0]}, the calibration says '
                           f'{size[0]}x{size[1]}')
    return img


def find_mav0(root):
    """The mav0 folder of an ASL dataset (ROOT/mav0 or ROOT itself)."""
    root = pathlib.Path(root)
    if not root.is_dir():
        raise DatasetError(f'{root}: no such folder')
    for cand in (root / 'mav0', root):
        if (cand / 'imu0').is_dir() or (cand / 'cam0').is_dir():
            return cand
    raise DatasetError(f'{root}: not an EuRoC/ASL folder (no mav0/imu0 or mav0/cam0)')


def default_truth_file(mav0):
    """The ASL csv of state_groundtruth_estimate0, else its TUM .txt; None if neither."""
    d = pathlib.Path(mav0) / TRUTH_DIR
    if (d / 'data.csv').is_file():
        return d / 'data.csv'
    txt = sorted(d.glob('*.txt')) if d.is_dir() else []
    return txt[0] if txt else None


class EurocDataset:
    """An ASL folder: calibration, IMU and truth read at once, images on demand."""

    def __init__(self, root, truth=None, images=True):
        self.mav0 = find_mav0(root)
        self.imu = read_imu(self.mav0 / 'imu0' / 'data.csv')
        self.camera = None
        self.image_ns = np.zeros(0, np.int64)
        self.image_files = []
        if images:
            cam = self.mav0 / 'cam0'
            self.camera = read_camera_yaml(cam / 'sensor.yaml')
            self.image_ns, self.image_files = read_image_index(cam)
        elif (self.mav0 / 'cam0' / 'sensor.yaml').is_file():
            self.camera = read_camera_yaml(self.mav0 / 'cam0' / 'sensor.yaml')
        truth = truth if truth is not None else default_truth_file(self.mav0)
        self.truth = read_truth(truth) if truth is not None else None

    def image(self, i):
        size = (self.camera.width, self.camera.height) if self.camera else None
        return load_image(self.image_files[i], size)


# -- frames --------------------------------------------------------------------------------
def check_rotation(R, what='rotation'):
    R = np.asarray(R, float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise DatasetError(f'{what}: not a 3x3 matrix')
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0:
        raise DatasetError(f'{what}: not a rotation (orthonormal, det +1)')
    return R


def parse_rotation(text, presets=IMU_ROTATIONS, option='--imu-rotation'):
    """A rotation of a preset name (default: R_flu_imu, euroc or identity) or 9 numbers,
    row-major; `option` names the argument in the error."""
    key = str(text).strip().lower()
    if key in presets:
        return presets[key].copy()
    try:
        vals = [float(v) for v in key.replace(',', ' ').replace(';', ' ').split()]
    except ValueError:
        vals = []
    if len(vals) != 9:
        raise DatasetError(f'{option} {text!r}: give a preset ({", ".join(presets)}) or 9 '
                           'numbers, row-major')
    return check_rotation(np.array(vals).reshape(3, 3), f'{option} {text!r}')


def rotate_vectors(R, v):
    """(N, 3) vectors v in frame b -> R v in frame a."""
    return np.asarray(v, float) @ np.asarray(R, float).T


def truth_to_base(q_world_imu, R_flu_imu):
    """Attitude (N, 4) w x y z (w >= 0) of base_link (FLU) in map: R_world_imu R_flu_imuᵀ."""
    q_imu_flu = rot.from_rotation(np.asarray(R_flu_imu, float).T)
    return np.array([rot.canonical(rot.mul(q, q_imu_flu)) for q in np.asarray(q_world_imu)])


def body_twist(ns, p, q):
    """Finite-difference twist in the body frame: (v_body (N, 3) m/s, w_body (N, 3) rad/s).

    Central differences inside, one-sided at the ends; zero with fewer than 2 samples.
    w from the relative rotation R_iᵀ R_j over [t_i, t_j], v = R_kᵀ (p_j − p_i)/(t_j − t_i).
    """
    n = len(ns)
    if n < 2:
        return np.zeros((n, 3)), np.zeros((n, 3))
    t = (np.asarray(ns, np.int64) - int(ns[0])) * 1e-9
    i = np.clip(np.arange(n) - 1, 0, n - 1)
    j = np.clip(np.arange(n) + 1, 0, n - 1)
    dt = (t[j] - t[i])[:, None]
    q = np.asarray(q, float)
    w = np.array([rot.to_rotvec(rot.mul(rot.conj(q[a]), q[b])) for a, b in zip(i, j)]) / dt
    dp = (np.asarray(p)[j] - np.asarray(p)[i]) / dt
    v = np.array([rot.to_rotation(qk).T @ d for qk, d in zip(q, dp)])
    return v, w


def camera_mount(R_flu_imu, T_BS):
    """cam0 in base_link: (R_flu_cam, camera_mount_rpy_deg, xyz [m]).

    camera_mount_rpy_deg is sim_node's / vslam_node's convention: R_flu_cam =
    R(roll, pitch, yaw) R_BODY_CAM_FORWARD with R = Rz(yaw) Ry(pitch) Rx(roll).
    """
    T = np.asarray(T_BS, float)
    R_flu_cam = np.asarray(R_flu_imu, float) @ T[:3, :3]
    R_mount = R_flu_cam @ R_BODY_CAM_FORWARD.T
    rpy_deg = np.degrees(rot.rotation_to_euler(R_mount))
    return R_flu_cam, rpy_deg, np.asarray(R_flu_imu) @ T[:3, 3]


def mount_rotation(rpy_deg):
    """R_body_cam of a camera_mount_rpy_deg (the inverse of camera_mount's second item)."""
    roll, pitch, yaw = np.radians(np.asarray(rpy_deg, float))
    return rot.euler_to_rotation(roll, pitch, yaw) @ R_BODY_CAM_FORWARD


def window(first_ns, start_s=0.0, duration_s=None):
    """[lo, hi] ns of a crop given in seconds from the first sample (hi None: to the end)."""
    lo = int(first_ns) + int(round(float(start_s) * 1e9))
    hi = None if duration_s is None else lo + int(round(float(duration_s) * 1e9))
    return lo, hi


def in_window(ns, lo, hi):
    ns = np.asarray(ns, np.int64)
    m = ns >= lo
    if hi is not None:
        m &= ns <= hi
    return m
