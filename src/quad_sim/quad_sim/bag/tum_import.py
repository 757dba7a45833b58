"""TUM RGB-D benchmark folders in the contract's frames: what bag_import writes for them.

No rclpy here (the messages are built by bag/messages.py with rosbags). The folder is read by
quad_common.tum (`rgb.txt`, `rgb/*.png`, `groundtruth.txt`, `accelerometer.txt`).

Frames: the truth is the pose of the colour camera's optical frame in the motion-capture
world (z up: taken as the contract's `map`). base_link is the camera with the mount
R_body_cam = R(camera_mount_rpy_deg) R_FORWARD (euroc.mount_rotation: the default forward
mount, optical z = body x, x = −y, y = −z, turned by vslam_node's camera_mount_rpy_deg), at
the camera's optical centre: R_map_base = R_world_cam R_body_camᵀ, position = the camera's.
The accelerometer goes to base_link by R_body_cam R_cam_accel (R_cam_accel default
tum.R_CAM_ACCEL_KINECT). The dataset has no gyroscope: /imu/data_raw marks it unknown
(REP-145: angular_velocity zero, angular_velocity_covariance[0] = −1), or carries a
synthetic one (tum.synthesize_gyro from the truth, in base_link, on a regular grid, with the
accelerometer linearly interpolated to its stamps). Stamps are the text's, exact in ns.
"""
import math
import os

import numpy as np
from quad_common import camera_calibration, tum
from quad_common import rotations as rot

from . import euroc, messages
from .common import BagError
from .messages import bag_events, bag_topics, TOPIC_IMAGE, TOPIC_IMU, TOPIC_INFO

ACCEL_ROTATIONS = {'kinect': tum.R_CAM_ACCEL_KINECT, 'identity': np.eye(3)}
UP_OK_DEG = 20.0        # median angle of the specific force to map up for "up: ok"


def is_tum_folder(path):
    return os.path.isfile(os.path.join(str(path), 'rgb.txt'))


def parse_accel_rotation(text):
    """R_cam_accel of a preset name (kinect, identity) or 9 numbers, row-major."""
    return euroc.parse_rotation(text, ACCEL_ROTATIONS, '--accel-rotation')


def parse_numbers(text, counts, what):
    """The floats of a quoted list (spaces or commas) whose length is one of counts."""
    try:
        vals = [float(v) for v in str(text).replace(',', ' ').split()]
    except ValueError:
        vals = []
    if len(vals) not in counts or not all(math.isfinite(v) for v in vals):
        n = ' or '.join(str(c) for c in counts)
        raise BagError(f'{what} {text!r}: expected {n} numbers')
    return vals


def parse_mount_rpy(text):
    return parse_numbers(text, (3,), '--mount-rpy')


def load_image(path, size=None):
    """(H, W) uint8 grey image of a PNG (colour converted with COLOR_BGR2GRAY)."""
    import cv2
    if not os.path.isfile(path):
        raise BagError(f'{path}: missing (listed in rgb.txt)')
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BagError(f'{path}: unreadable image')
    if img.dtype != np.uint8:
        raise BagError(f'{path}: {img.dtype} image (8-bit expected)')
    if img.ndim == 3:
        codes = {3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}
        if img.shape[2] not in codes:
            raise BagError(f'{path}: image with {img.shape[2]} channels')
        img = cv2.cvtColor(img, codes[img.shape[2]])
    if size is not None and (img.shape[1], img.shape[0]) != tuple(size):
        raise BagError(f'{path}: image {img.shape[1]}x{img.shape[0]}, the calibration says '
                       f'{size[0]}x{size[1]}')
    return img


def camera_for_folder(folder, size, calibration=None, intrinsics=None):
    """(camera_calibration.CameraCalibration, where it came from) of a TUM folder's camera:
    the calibration file, else the intrinsics 'fx fy cx cy [k1 k2 p1 p2 [k3]]', else the
    benchmark's values for the Freiburg camera the folder's name names. size: (w, h) of the
    images (the calibration file must agree)."""
    if calibration is not None:
        cal = camera_calibration.load(calibration)
        if cal.distortion_model != 'plumb_bob':
            raise BagError(f'{calibration}: distortion_model {cal.distortion_model}: the '
                           'camera_info of the contract is plumb_bob')
        if size is not None and (cal.width, cal.height) != tuple(size):
            raise BagError(f'{calibration}: calibration for {cal.width}x{cal.height}, the '
                           f'images are {size[0]}x{size[1]}')
        return cal, str(calibration)
    if size is None:
        raise BagError(f'{folder}: no image to take the size from: give --calibration FILE')
    if intrinsics is not None:
        v = parse_numbers(intrinsics, (4, 8, 9), '--intrinsics')
        return (camera_calibration.from_intrinsics(*size, *v[:4], v[4:] or (0.0,) * 5),
                '--intrinsics')
    name = os.path.basename(os.path.normpath(str(folder)))
    known = tum.camera_for(name)
    if known is None:
        raise BagError(f'{folder}: no calibration: the folder name names no Freiburg camera '
                       '(freiburg1/2/3, fr1/2/3): give --calibration FILE or --intrinsics '
                       '"fx fy cx cy k1 k2 p1 p2 k3"')
    (fx, fy, cx, cy), dist = known
    key = next(k for k, v in tum.FREIBURG.items() if v == known)
    return (camera_calibration.from_intrinsics(*size, fx, fy, cx, cy, dist, key),
            f'the {key} values of the benchmark (from the folder name)')


class TumConversion:
    """A TUM folder in the contract's frames, cropped: what bag_import writes.

    The bag spans the frames (from the first to the last selected one; without images the
    truth and accelerometer): --start / --duration count from the first frame.
    """

    def __init__(self, folder, calibration=None, intrinsics=None, mount_rpy=(0.0, 0.0, 0.0),
                 R_cam_accel=tum.R_CAM_ACCEL_KINECT, start_s=0.0, duration_s=None,
                 images=True, gyro=None):
        seq = self.seq = tum.load(folder)
        self.folder = seq.folder
        self.mount_rpy = [float(v) for v in mount_rpy]
        self.R_bc = euroc.mount_rotation(self.mount_rpy)
        self.R_ca = euroc.check_rotation(R_cam_accel, 'accelerometer rotation')
        self.gyro_spec = gyro
        images = images and len(seq.frame_ns) > 0
        if images:
            first, last = int(seq.frame_ns[0]), int(seq.frame_ns[-1])
        else:
            starts = [int(a[0]) for a in (seq.truth_ns, seq.accel_ns) if len(a)]
            if not starts:
                raise BagError(f'{self.folder}: no images selected, no groundtruth.txt and no '
                               'accelerometer.txt: nothing to write')
            first, last = min(starts), None
        self.first_ns = first
        self.lo, self.hi = euroc.window(first, start_s, duration_s)
        if last is not None:
            self.hi = last if self.hi is None else min(self.hi, last)
        self.image_idx = (np.flatnonzero(euroc.in_window(seq.frame_ns, self.lo, self.hi))
                          if images else np.zeros(0, int))
        if images and not len(self.image_idx):
            raise BagError(f'{self.folder}: no frame in the selected window (--start '
                           f'{start_s:g} s of {(last - first) / 1e9:.3f} s)')
        missing = [seq.frame_paths[i] for i in self.image_idx
                   if not os.path.isfile(seq.frame_paths[i])]
        if missing:
            raise BagError(f'{missing[0]}: missing (listed in {self.folder}/rgb.txt; '
                           f'{len(missing)} missing)')
        self.size = None
        if len(self.image_idx):
            img = load_image(seq.frame_paths[self.image_idx[0]])
            self.size = (img.shape[1], img.shape[0])
        self.camera, self.camera_source = (None, None)
        if len(self.image_idx):
            self.camera, self.camera_source = camera_for_folder(
                self.folder, self.size, calibration, intrinsics)
        # truth: base_link in map
        self.truth_idx = np.zeros(0, int)
        if len(seq.truth_ns):
            self.truth_idx = np.flatnonzero(euroc.in_window(seq.truth_ns, self.lo, self.hi))
            q_cam_body = rot.from_rotation(self.R_bc.T)
            q = rot.mul_many(seq.truth_q, q_cam_body)
            q[q[:, 0] < 0] *= -1.0
            self.truth_q = q
            # twist from the whole truth (central differences also at the crop's edges)
            self.truth_v, self.truth_w = euroc.body_twist(seq.truth_ns, seq.truth_p, q)
        # IMU
        self.gyro_bias = None
        self.gyro_var = 0.0
        R_ba = self.R_bc @ self.R_ca
        if gyro is None:
            sel = (np.flatnonzero(euroc.in_window(seq.accel_ns, self.lo, self.hi))
                   if len(seq.accel_ns) else np.zeros(0, int))
            self.imu_ns = seq.accel_ns[sel] if len(sel) else np.zeros(0, np.int64)
            self.imu_accel = euroc.rotate_vectors(R_ba, seq.accel[sel]).reshape(-1, 3)
            self.imu_gyro = None
        else:
            self._synthesize(gyro, R_ba)
        if not len(self.imu_ns) and not len(self.image_idx) and not len(self.truth_idx):
            raise BagError(f'{self.folder}: nothing in the selected window')

    def _synthesize(self, spec, R_ba):
        seq = self.seq
        if len(seq.truth_ns) < 3:
            raise BagError(f'{self.folder}/groundtruth.txt: missing or too short: the '
                           'synthetic gyro is made from the truth')
        if len(seq.accel_ns) < 2:
            raise BagError(f'{self.folder}/accelerometer.txt: missing or too short: the '
                           'synthetic IMU interpolates the accelerometer')
        t0, t1 = tum.gyro_span(seq, spec)
        g_lo = max(self.lo, int(math.ceil((t0 + 1e-6) * 1e9)), int(seq.accel_ns[0]))
        g_hi = min(int(math.floor((t1 - 1e-6) * 1e9)), int(seq.accel_ns[-1]))
        if self.hi is not None:
            g_hi = min(g_hi, self.hi)
        period = 1e9 / spec.rate_hz
        k0 = int(math.ceil((g_lo - self.lo) / period))
        k1 = int(math.floor((g_hi - self.lo) / period))
        if k1 < k0:
            raise BagError(f'{self.folder}: the truth and accelerometer do not cover the '
                           'selected window: no synthetic IMU sample')
        ns = self.lo + np.round(np.arange(k0, k1 + 1) * period).astype(np.int64)
        _, gyro, bias = tum.synthesize_gyro(seq, spec, self.R_bc, t=ns * 1e-9)
        ref = int(seq.accel_ns[0])
        x = (seq.accel_ns - ref) * 1e-9
        xq = (ns - ref) * 1e-9
        acc = np.column_stack([np.interp(xq, x, seq.accel[:, i]) for i in range(3)])
        self.imu_ns = ns
        self.imu_gyro = gyro
        self.imu_accel = euroc.rotate_vectors(R_ba, acc)
        self.gyro_bias = bias
        self.gyro_var = spec.noise_density ** 2 * spec.rate_hz

    # -- what is written -------------------------------------------------------------------
    def events(self):
        """(ns, topic, index) of every message, in bag order."""
        return bag_events(((ns, k) for k, ns in enumerate(self.imu_ns)),
                          ((self.seq.frame_ns[i], i) for i in self.image_idx),
                          ((self.seq.truth_ns[i], i) for i in self.truth_idx))

    def topics(self):
        return bag_topics(len(self.imu_ns), len(self.image_idx), len(self.truth_idx))

    def image(self, i):
        return load_image(self.seq.frame_paths[i], self.size)

    def span_ns(self):
        """(first, last) stamp written."""
        ev = self.events()
        return ev[0][0], ev[-1][0]

    # -- checks and descriptions -----------------------------------------------------------
    def up_check(self):
        """(mean specific force in map over the window (3,), median angle to +z [deg]) of the
        accelerometer as written, turned into map by the truth; None without both."""
        if not len(self.imu_ns) or len(self.seq.truth_ns) < 2:
            return None
        ref = int(self.seq.truth_ns[0])
        t_truth = (self.seq.truth_ns - ref) * 1e-9
        t = (self.imu_ns - ref) * 1e-9
        inside = (t >= t_truth[0]) & (t <= t_truth[-1])
        if not inside.any():
            return None
        q = rot.slerp_many(t_truth, self.truth_q, t[inside])
        f = np.einsum('nij,nj->ni', rot.to_rotation_many(q), self.imu_accel[inside])
        cos = f[:, 2] / np.maximum(np.linalg.norm(f, axis=1), 1e-9)
        return f.mean(axis=0), float(np.degrees(np.median(np.arccos(np.clip(cos, -1, 1)))))

    def imu_description(self):
        """Comment lines (without '# ') saying what /imu/data_raw holds."""
        if self.imu_gyro is None:
            return ['/imu/data_raw: the accelerometer only, at its own stamps (the dataset has',
                    'no gyroscope): the gyro is marked unknown (angular_velocity zero,',
                    'angular_velocity_covariance[0] = -1), so dcm_node refuses the samples and',
                    'publishes no /imu/data; vslam_node runs on the images alone (its world is',
                    'its first frame): score it by the relative attitude.']
        s = self.gyro_spec
        b = np.degrees(self.gyro_bias)
        return [f'/imu/data_raw: SYNTHETIC gyro at {s.rate_hz:g} Hz made from the motion-capture',
                f'truth (quad_common.tum.synthesize_gyro, seed {s.seed}): constant bias '
                f'{s.bias_dps:g} deg/s',
                f'(in base_link ({b[0]:.4f}, {b[1]:.4f}, {b[2]:.4f}) deg/s), white noise '
                f'{s.noise_density:g} rad/s/sqrt(Hz),',
                f'bias random walk {s.bias_walk:g} rad/s^2/sqrt(Hz), clock '
                f'{s.offset_s * 1e3:g} ms behind the truth; the',
                'accelerometer (real) linearly interpolated to its stamps.']


TUM_PARAMS_TEMPLATE = """\
# Estimators for scripts/replay.sh on the bag {bag}
# written by bag_import from the TUM RGB-D folder {source}:
# experiments/replay.yaml plus the camera's mounting in base_link,
# R_flu_cam = R(camera_mount_rpy_deg) R_forward (see src/quad_sim/README.md).
{imu}
/dcm_node:
  ros__parameters:
    use_sim_time: true
    use_mag: false       # the dataset has no magnetometer (no 1 s wait for one)
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: {align}
    align_delay: 1.0
    camera_mount_rpy_deg: [{roll:.4f}, {pitch:.4f}, {yaw:.4f}]
{extra}"""


def params_text(conv, bag):
    synthetic = conv.imu_gyro is not None
    roll, pitch, yaw = conv.mount_rpy
    extra = ('    # motion_model: gyro   # V-SLAM aided by the synthetic gyro of /imu/data_raw\n'
             if synthetic else '')
    return TUM_PARAMS_TEMPLATE.format(
        bag=bag, source=conv.folder, imu='\n'.join('# ' + ln for ln in conv.imu_description()),
        align='true' if synthetic else 'false      # no /imu/data to align to',
        roll=roll, pitch=pitch, yaw=yaw, extra=extra)


def write_bag(conv, out, storage='mcap', compress=False, progress=None):
    """Write conv into the bag directory `out`; returns {topic: count}."""
    info = conv.camera.camera_info() if len(conv.image_idx) else None
    seq = conv.seq

    def build(msgs, ns, topic, i):
        if topic == TOPIC_IMU:
            gyro = None if conv.imu_gyro is None else conv.imu_gyro[i]
            return msgs.imu(ns, gyro, conv.imu_accel[i], gyro_var=conv.gyro_var)
        if topic == TOPIC_INFO:
            return msgs.camera_info(ns, info)
        if topic == TOPIC_IMAGE:
            return msgs.image(ns, conv.image(i))
        return msgs.odometry(ns, seq.truth_p[i], conv.truth_q[i], conv.truth_v[i],
                             conv.truth_w[i])

    custom = {'quad_sim.bag_import.source': f'TUM RGB-D {conv.folder}',
              'quad_sim.bag_import.imu': ' '.join(conv.imu_description())}
    return messages.write_bag(out, conv.topics(), conv.events(), build, storage, compress,
                              progress, custom=custom)
