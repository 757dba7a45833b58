"""Camera calibration YAML of ROS's camera_calibration_parsers format, read without ROS.

    image_width: 640
    image_height: 480
    camera_name: kinect
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}        # optional, default I
    projection_matrix: {rows: 3, cols: 4, data: [...]}           # optional, default [K | 0]

`load(path)` / `parse(text)` give a `CameraCalibration`; anything else raises
`CalibrationError` with a one-line reason (naming the file for `load`). `dump(cal)` writes
the same format (what ROS's camera_calibration writes). `camera_info()` gives the fields of a
sensor_msgs/CameraInfo.
"""
from dataclasses import dataclass, field

import numpy as np
import yaml

# distortion model -> number of coefficients
MODELS = {'plumb_bob': 5, 'rational_polynomial': 8}


class CalibrationError(ValueError):
    """A calibration that cannot be read or is inconsistent; the message is one line."""


@dataclass
class CameraCalibration:
    width: int                                   # [px]
    height: int                                  # [px]
    K: np.ndarray                                # 3×3 camera matrix [px]
    D: np.ndarray                                # distortion coefficients [-]
    distortion_model: str = 'plumb_bob'
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray = None                         # 3×4 projection matrix [px]; None: [K | 0]
    camera_name: str = ''

    def __post_init__(self):
        if self.P is None:
            self.P = np.hstack([np.asarray(self.K, float), np.zeros((3, 1))])

    def camera_info(self):
        """Fields of sensor_msgs/CameraInfo: width, height, distortion_model, d, k, r, p."""
        return {'width': int(self.width), 'height': int(self.height),
                'distortion_model': self.distortion_model,
                'd': [float(v) for v in np.ravel(self.D)],
                'k': [float(v) for v in np.ravel(self.K)],
                'r': [float(v) for v in np.ravel(self.R)],
                'p': [float(v) for v in np.ravel(self.P)]}


def from_intrinsics(width, height, fx, fy, cx, cy, dist=(0.0,) * 5, name=''):
    """A plumb_bob CameraCalibration of pinhole intrinsics and k1 k2 p1 p2 [k3]."""
    d = [float(v) for v in dist]
    if len(d) not in (4, 5):
        raise CalibrationError(f'plumb_bob needs 4 or 5 distortion coefficients, got {len(d)}')
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], float)
    cal = CameraCalibration(int(width), int(height), K, np.array(d + [0.0] * (5 - len(d))),
                            camera_name=name)
    _check(cal)
    return cal


def _matrix(doc, key, rows, cols, required=True):
    node = doc.get(key)
    if node is None:
        if required:
            raise CalibrationError(f'no {key!r}')
        return None
    if not isinstance(node, dict) or 'data' not in node:
        raise CalibrationError(f'{key!r} must be a mapping with rows, cols and data')
    try:
        data = np.asarray(node['data'], dtype=float).ravel()
        r = int(node.get('rows', rows))
        c = int(node.get('cols', cols if cols else data.size))
    except (TypeError, ValueError):
        raise CalibrationError(f'{key!r}: data must be numbers') from None
    if data.size != r * c or (rows and r != rows) or (cols and c != cols):
        raise CalibrationError(f'{key!r}: {data.size} values do not fit {r}x{c}')
    if not np.all(np.isfinite(data)):
        raise CalibrationError(f'{key!r} has non-finite values')
    return data.reshape(r, c)


def _check(cal):
    if cal.width <= 0 or cal.height <= 0:
        raise CalibrationError('image_width and image_height must be positive')
    K = np.asarray(cal.K, float)
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CalibrationError('camera matrix focal lengths must be positive and finite')
    if not np.all(np.isfinite(cal.D)):
        raise CalibrationError('distortion coefficients must be finite')
    want = MODELS.get(cal.distortion_model)
    if want is None:
        raise CalibrationError(f'unsupported distortion_model {cal.distortion_model!r} '
                               f'({" or ".join(MODELS)})')
    if np.size(cal.D) != want:
        raise CalibrationError(f'{cal.distortion_model} needs {want} distortion coefficients, '
                               f'got {np.size(cal.D)}')


def parse(text):
    """CameraCalibration of the text of a camera_calibration YAML."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(e, 'problem', None) or type(e).__name__
        raise CalibrationError(f'not valid YAML{where}: {problem}') from None
    if not isinstance(doc, dict):
        raise CalibrationError('not a camera_calibration YAML: the document must be a mapping')
    if 'camera_matrix' not in doc:
        raise CalibrationError('not a camera_calibration YAML (no camera_matrix)')
    try:
        width, height = int(doc['image_width']), int(doc['image_height'])
    except (KeyError, TypeError, ValueError):
        raise CalibrationError('needs integer image_width and image_height') from None
    K = _matrix(doc, 'camera_matrix', 3, 3)
    model = str(doc.get('distortion_model', 'plumb_bob'))
    Dm = _matrix(doc, 'distortion_coefficients', 1, 0, required=False)
    D = np.zeros(MODELS.get(model, 5)) if Dm is None else Dm.ravel()
    R = _matrix(doc, 'rectification_matrix', 3, 3, required=False)
    P = _matrix(doc, 'projection_matrix', 3, 4, required=False)
    cal = CameraCalibration(width, height, K, D, model, np.eye(3) if R is None else R, P,
                            str(doc.get('camera_name', '') or ''))
    _check(cal)
    return cal


def load(path):
    """CameraCalibration of a camera_calibration YAML file; CalibrationError names the file."""
    try:
        with open(path, 'r') as f:
            text = f.read()
    except UnicodeDecodeError:
        raise CalibrationError(f'{path}: not a text file') from None
    except OSError as e:
        raise CalibrationError(f'{path}: cannot read: {e.strerror or e}') from None
    try:
        return parse(text)
    except CalibrationError as e:
        raise CalibrationError(f'{path}: {e}') from None


def _yaml_matrix(m, rows, cols):
    data = ', '.join(repr(float(v)) for v in np.ravel(m))
    return f'  rows: {rows}\n  cols: {cols}\n  data: [{data}]\n'


def dump(cal):
    """The camera_calibration YAML text of a CameraCalibration (parse(dump(cal)) == cal)."""
    _check(cal)
    return (f'image_width: {int(cal.width)}\n'
            f'image_height: {int(cal.height)}\n'
            f'camera_name: {cal.camera_name or "camera"}\n'
            'camera_matrix:\n' + _yaml_matrix(cal.K, 3, 3) +
            f'distortion_model: {cal.distortion_model}\n'
            'distortion_coefficients:\n' + _yaml_matrix(cal.D, 1, np.size(cal.D)) +
            'rectification_matrix:\n' + _yaml_matrix(cal.R, 3, 3) +
            'projection_matrix:\n' + _yaml_matrix(cal.P, 3, 4))
