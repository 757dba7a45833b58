"""The only module that knows both numpy and ROS messages (images, camera info, poses, status).

Quaternions are w-first inside the core; messages carry x, y, z, w (quad_common.rotations
to_xyzw / from_xyzw is the one place that swaps them).
"""
import numpy as np
from quad_common.rotations import from_xyzw, to_xyzw

from . import quaternion as quat
from .camera_model import CameraModel

_SUPPORTED_DISTORTION = ('plumb_bob', 'rational_polynomial', '')


def quat_msg_to_wxyz(q):
    """geometry_msgs/Quaternion (x, y, z, w) → core w-first array."""
    return from_xyzw([q.x, q.y, q.z, q.w])


def wxyz_to_quat_msg(q, msg):
    msg.x, msg.y, msg.z, msg.w = (float(v) for v in to_xyzw(q))
    return msg


def vector3_to_array(v):
    """geometry_msgs/Vector3 → (3,) array."""
    return np.array([v.x, v.y, v.z], dtype=float)


xyzw_to_wxyz = from_xyzw
wxyz_to_xyzw = to_xyzw


def image_to_mono8(msg):
    """sensor_msgs/Image → (H×W uint8 array, converted-from encoding or None).

    mono8 is used as is; mono16, rgb8, bgr8, rgba8 and bgra8 are converted. Raises
    ValueError for other encodings or inconsistent sizes.
    """
    import cv2
    enc = msg.encoding.lower()
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    chans = {'mono8': 1, '8uc1': 1, 'mono16': 2, '16uc1': 2, 'rgb8': 3, 'bgr8': 3,
             'rgba8': 4, 'bgra8': 4}
    if enc not in chans:
        raise ValueError(f'unsupported image encoding {msg.encoding!r} '
                         '(mono8, mono16, rgb8, bgr8, rgba8, bgra8)')
    bpp = chans[enc]
    if h <= 0 or w <= 0 or step < w * bpp or len(msg.data) < step * h:
        raise ValueError(f'image data ({len(msg.data)} bytes, step {step}) does not fit '
                         f'{w}x{h} {msg.encoding}')
    buf = np.frombuffer(msg.data, dtype=np.uint8, count=step * h).reshape(h, step)
    if enc in ('mono8', '8uc1'):
        return buf[:, :w] if step != w else buf, None
    if enc in ('mono16', '16uc1'):
        dt = np.dtype('>u2') if msg.is_bigendian else np.dtype('<u2')
        a16 = buf[:, :2 * w].copy().view(dt).reshape(h, w)
        return (a16 >> 8).astype(np.uint8), enc
    img = buf[:, :w * bpp].reshape(h, w, bpp)
    code = {'rgb8': cv2.COLOR_RGB2GRAY, 'bgr8': cv2.COLOR_BGR2GRAY,
            'rgba8': cv2.COLOR_RGBA2GRAY, 'bgra8': cv2.COLOR_BGRA2GRAY}[enc]
    return cv2.cvtColor(np.ascontiguousarray(img), code), enc


def mono8_to_image(img, msg):
    """H×W uint8 → sensor_msgs/Image (fills an existing message)."""
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = 'mono8'
    msg.is_bigendian = 0
    msg.step = int(img.shape[1])
    msg.data = np.ascontiguousarray(img).tobytes()
    return msg


def bgr8_to_image(img, msg):
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = 'bgr8'
    msg.is_bigendian = 0
    msg.step = int(img.shape[1]) * 3
    msg.data = np.ascontiguousarray(img).tobytes()
    return msg


def camera_info_to_model(msg):
    """sensor_msgs/CameraInfo → CameraModel; ValueError for unusable calibrations."""
    model = msg.distortion_model
    if model not in _SUPPORTED_DISTORTION:
        raise ValueError(f'unsupported distortion model {model!r}')
    K = np.asarray(msg.k, dtype=float)
    if K.size != 9 or not np.all(np.isfinite(K)) or K[0] <= 0 or K[4] <= 0:
        raise ValueError('camera info has no valid camera matrix K (uncalibrated camera?)')
    D = np.asarray(msg.d, dtype=float)
    if model == '' and np.any(D != 0):
        raise ValueError('camera info has distortion coefficients but no distortion model')
    if model == 'plumb_bob' and D.size not in (0, 5):
        raise ValueError(f'plumb_bob needs 5 distortion coefficients, got {D.size}')
    if model == 'rational_polynomial' and D.size not in (0, 8):
        raise ValueError(f'rational_polynomial needs 8 distortion coefficients, got {D.size}')
    return CameraModel.from_camera_info(msg.width, msg.height, K, D)


def calibration_to_camera_info(cal, msg, scale=(1.0, 1.0)):
    """CameraCalibration → sensor_msgs/CameraInfo (K and P scaled by (sx, sy) if binned)."""
    sx, sy = scale
    S = np.diag([sx, sy, 1.0])
    msg.width = int(round(cal.width * sx))
    msg.height = int(round(cal.height * sy))
    msg.distortion_model = cal.distortion_model
    msg.d = [float(v) for v in cal.D]
    msg.k = [float(v) for v in (S @ cal.K).ravel()]
    msg.r = [float(v) for v in np.asarray(cal.R).ravel()]
    msg.p = [float(v) for v in (S @ cal.P).ravel()]
    return msg


def fill_pose(res, pose):
    """FrameResult → geometry_msgs/Pose."""
    p = res.p_map
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
    wxyz_to_quat_msg(res.q_map_body, pose.orientation)
    return pose


def covariance_rpy(res):
    """6×6 x y z roll pitch yaw covariance (small-angle errors about the map axes)."""
    return [float(v) for v in np.asarray(res.cov6).ravel()]


def points_to_cloud(points, msg):
    """(N×3) → sensor_msgs/PointCloud2 with float32 x, y, z (header filled by the caller)."""
    from sensor_msgs.msg import PointField
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    msg.height = 1
    msg.width = int(pts.shape[0])
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate('xyz')]
    msg.is_bigendian = False
    msg.point_step = 12
    msg.row_step = 12 * msg.width
    msg.is_dense = True
    msg.data = pts.tobytes()
    return msg


def cloud_to_points(msg):
    return np.frombuffer(bytes(msg.data), dtype=np.float32).reshape(-1, 3)


def fill_status(res, msg, frames_dropped=0, frames_skipped=0, resets=0):
    """FrameResult → quad_interfaces/VslamStatus (header, processing time and latency are the
    caller's: they are the node's). `resets`: re-initialisations the node did on its own (a
    new calibration), added to the filter's reset_count."""
    msg.state = int(res.state)
    msg.features_in_map = res.features_in_map
    msg.features_predicted = res.features_predicted
    msg.features_matched = res.features_matched
    msg.features_added = res.features_added
    msg.features_removed = res.features_removed
    msg.mean_nis = float(res.mean_nis)
    msg.frames_dropped = int(frames_dropped)
    msg.frames_skipped = int(frames_skipped)
    msg.reset_count = int(res.reset_count + resets)
    msg.update_failures = int(res.update_failures)
    msg.warp_failures = int(res.warp_failures)
    return msg


def rpy_deg(q_wxyz):
    return np.degrees(quat.to_euler_rpy(q_wxyz))
