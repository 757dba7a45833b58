"""Camera calibration YAML (the ROS camera_calibration_parsers format) → the filter's camera
model. Reading and checking the file is quad_common.camera_calibration's; this adds `model()`."""
from quad_common import camera_calibration as cc
from quad_common.camera_calibration import CalibrationError  # noqa: F401  (re-exported)

from .camera_model import CameraModel


class CameraCalibration(cc.CameraCalibration):
    def model(self):
        return CameraModel.from_camera_info(self.width, self.height, self.K.ravel(), self.D)


def _with_model(cal):
    return CameraCalibration(cal.width, cal.height, cal.K, cal.D, cal.distortion_model, cal.R,
                             cal.P, cal.camera_name)


def parse_calibration(text):
    """CameraCalibration of the text of a camera_calibration YAML (CalibrationError)."""
    return _with_model(cc.parse(text))


def load_calibration(path):
    """CameraCalibration of a camera_calibration YAML file; CalibrationError names the file."""
    return _with_model(cc.load(path))
