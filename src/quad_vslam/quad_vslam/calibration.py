"""Camera calibration YAML (the ROS camera_calibration_parsers format) → CameraCalibration."""
from dataclasses import dataclass, field

import numpy as np
import yaml

from .camera_model import CameraModel


class CalibrationError(ValueError):
    pass


@dataclass
class CameraCalibration:
    width: int                                   # [px]
    height: int                                  # [px]
    K: np.ndarray                                # 3×3 camera matrix [px]
    D: np.ndarray                                # distortion coefficients [-]
    distortion_model: str = 'plumb_bob'
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray = None                         # 3×4 projection matrix [px]
    camera_name: str = ''

    def model(self):
        return CameraModel.from_camera_info(self.width, self.height, self.K.ravel(), self.D)


def _matrix(doc, key, rows, cols, required=True):
    node = doc.get(key)
    if node is None:
        if required:
            raise CalibrationError(f'calibration has no {key!r}')
        return None
    if not isinstance(node, dict) or 'data' not in node:
        raise CalibrationError(f'{key!r} must be a mapping with rows, cols and data')
    data = np.asarray(node['data'], dtype=float).ravel()
    r = int(node.get('rows', rows))
    c = int(node.get('cols', cols if cols else data.size))
    if data.size != r * c or (rows and r != rows) or (cols and c != cols):
        raise CalibrationError(f'{key!r}: {data.size} values do not fit {r}x{c}')
    if not np.all(np.isfinite(data)):
        raise CalibrationError(f'{key!r} has non-finite values')
    return data.reshape(r, c)


def parse_calibration(text):
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(e, 'problem', None) or type(e).__name__
        raise CalibrationError(f'calibration is not valid YAML{where}: {problem}') from e
    if not isinstance(doc, dict):
        raise CalibrationError('calibration YAML must be a mapping')
    try:
        width, height = int(doc['image_width']), int(doc['image_height'])
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationError('calibration needs integer image_width and image_height') from e
    if width <= 0 or height <= 0:
        raise CalibrationError('image_width and image_height must be positive')
    K = _matrix(doc, 'camera_matrix', 3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CalibrationError('camera_matrix focal lengths must be positive')
    model = str(doc.get('distortion_model', 'plumb_bob'))
    Dm = _matrix(doc, 'distortion_coefficients', 1, 0, required=False)
    D = np.zeros(5) if Dm is None else Dm.ravel()
    if model not in ('plumb_bob', 'rational_polynomial'):
        raise CalibrationError(f'unsupported distortion_model {model!r} '
                               '(plumb_bob or rational_polynomial)')
    if model == 'plumb_bob' and D.size != 5:
        raise CalibrationError(f'plumb_bob needs 5 distortion coefficients, got {D.size}')
    if model == 'rational_polynomial' and D.size != 8:
        raise CalibrationError(f'rational_polynomial needs 8 coefficients, got {D.size}')
    R = _matrix(doc, 'rectification_matrix', 3, 3, required=False)
    P = _matrix(doc, 'projection_matrix', 3, 4, required=False)
    if P is None:
        P = np.hstack([K, np.zeros((3, 1))])
    return CameraCalibration(width, height, K, D, model, np.eye(3) if R is None else R, P,
                             str(doc.get('camera_name', '')))


def load_calibration(path):
    try:
        with open(path, 'r') as f:
            text = f.read()
    except OSError as e:
        raise CalibrationError(f'cannot read calibration file {path}: {e}') from e
    except UnicodeDecodeError:
        raise CalibrationError(f'{path}: calibration is not valid YAML (not text)') from None
    try:
        return parse_calibration(text)
    except CalibrationError as e:
        raise CalibrationError(f'{path}: {e}') from None
