"""Real-image rotation sequences with exact attitude truth (pure numpy + OpenCV, no rclpy).

A real frame, taken by camera 0 with attitude R_map_cam0, is re-rendered as the same camera
would see it after a pure rotation R_map_camk (the infinite homography, exact for any scene
depth because the optical centre does not move):

    for each output pixel u:  d_k = undistort(u)            (ray in camera k, normalised)
                              d_0 = R_cam0_camk d_k          (same ray in camera 0)
                              source pixel = distort(project(d_0))   (source lens)

and the output image is cv2.remap of the source at those pixels (bilinear, constant border).
Output pixels whose source lies outside the source image (or behind camera 0, or beyond the
radius where the source lens model stays monotonic) are INVALID: they are set to `fill`
(default 0) and reported by the valid mask (`frames(with_mask=True)`, `render`).

Frames: body FLU (x forward, y left, z up), map ENU (REP-103); camera_optical z forward,
x right, y down. Truth is the body attitude R_map_body(t) = R_map_body0 · R_profile(t), with
R_profile = Rz(yaw) Ry(pitch) Rx(roll) of the motion profile (ZYX Euler, as the thesis), and
R_map_cam = R_map_body · R_body_cam (default forward camera, as quad_vslam's
slam.R_BODY_CAM_FORWARD). The source image is the view at R_map_body0 (default: level,
zero yaw), i.e. at t = 0 and during the initial hold.

    seq = RotationSequence(image, K, D, profile='hand', duration=10.0)
    for t, image, R_map_body in seq.frames():
        ...
    t, gyro, accel = seq.imu(rate=200.0)

Time t starts at 0; a frame is stamped at mid-exposure (its truth is R_map_body(t)). The
synthetic IMU is exact (gyro = body rate of the profile, analytic for the built-in profiles,
accel = R_map_body^T [0, 0, g]) plus optional noise/bias.
"""
import dataclasses
import math
import os
import pathlib
import sys

import cv2
import numpy as np
from quad_common import contract
from quad_common import rotations as rot
import yaml

from .params import VehicleParams

G = VehicleParams().g  # the simulator's gravity [m/s^2]
R_BODY_CAM_FORWARD = np.array(contract.R_BODY_CAM_FORWARD)
PROFILES = ('static', 'slow', 'hand', 'fast')
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


class RotationSequenceError(ValueError):
    """Bad input (image, calibration, options); the message is one line."""


# -- rotations (rotation matrices; the mathematics is quad_common.rotations) ---------------
def euler_to_rot(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX, body -> world); scalars or arrays (N,) -> (N,3,3)."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, float) for a in (roll, pitch, yaw)))
    m = [rot.euler_to_rotation(*v) for v in zip(r.ravel(), p.ravel(), y.ravel())]
    return np.array(m).reshape(r.shape + (3, 3))


def rot_to_euler(m):
    """(roll, pitch, yaw) [rad] of a ZYX rotation matrix."""
    return tuple(float(a) for a in rot.rotation_to_euler(m))


def rot_exp(v):
    """Rotation matrix of a rotation vector."""
    return rot.to_rotation(rot.from_rotvec(v))


def rot_log(m):
    """Rotation vector of a rotation matrix (angle <= pi)."""
    return rot.to_rotvec(rot.from_rotation(m))


def angle_between(r1, r2):
    """Rotation angle [rad] of r1^T r2 (rotation matrices)."""
    return rot.angle_between(rot.from_rotation(r1), rot.from_rotation(r2))


def _check_rotation(m, name):
    m = np.asarray(m, float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)) \
            or np.abs(m @ m.T - np.eye(3)).max() > 1e-6 or np.linalg.det(m) < 0:
        raise RotationSequenceError(f'{name} must be a 3x3 rotation matrix')
    return m


# -- motion profiles ------------------------------------------------------------------------
def _smooth(x):
    """Quintic smoothstep 0 -> 1 on [0, 1] (zero slope and curvature at both ends), derivative."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2


def euler_rates_to_body(rpy, drpy):
    """Body angular rate (FLU) from ZYX Euler angles and their rates, (N,3) arrays."""
    rpy, drpy = np.asarray(rpy, float), np.asarray(drpy, float)
    w = [rot.euler_rates_to_body(a[0], a[1], *d)
         for a, d in zip(rpy.reshape(-1, 3), drpy.reshape(-1, 3))]
    return np.array(w).reshape(rpy.shape)


class Profile:
    """Relative body rotation R_profile(t) (identity at the reference pose) and its body rate.

    Subclasses implement rotation(t) and body_rate(t) for arrays t (N,) -> (N,3,3), (N,3).
    """

    name = 'custom'

    def rotation(self, t):
        raise NotImplementedError

    def body_rate(self, t):
        """Body rate by a central difference of R on a 1e-5 s step (error ~1e-9 rad/s)."""
        t = np.atleast_1d(np.asarray(t, float))
        h = 1e-5
        ra, rb = self.rotation(t - h), self.rotation(t + h)
        return np.array([rot_log(a.T @ b) / (2 * h) for a, b in zip(ra, rb)])


class EulerProfile(Profile):
    """ZYX Euler angles as sums of sinusoids (faded in after a hold) plus quick yaw turns.

    terms: {'roll'|'pitch'|'yaw': [(amplitude rad, frequency Hz, phase rad), ...]}, each term
    A sin(2 pi f tau + ph) with tau = t - hold, multiplied by a smooth fade-in over `fade` s;
    turns: [(tau_start, duration, yaw change rad)] quintic yaw steps. The whole motion is
    scaled by one factor (<= 1) so that the peak body-rate norm on [0, t_max] is at most
    max_rate [rad/s] (None: no limit).
    """

    def __init__(self, name, terms=None, turns=(), hold=0.5, fade=1.0, max_rate=None,
                 t_max=10.0):
        self.name = name
        self.terms = {a: list((terms or {}).get(a, ())) for a in ('roll', 'pitch', 'yaw')}
        self.turns = list(turns)
        self.hold = float(hold)
        self.fade = max(1e-6, float(fade))
        self.gain = 1.0
        self.max_rate = max_rate
        if max_rate is not None:
            grid = np.linspace(0.0, max(t_max, 1e-3), int(max(t_max, 1e-3) * 1000) + 2)
            for _ in range(6):  # rates are nearly linear in the gain: converges in 2-3 steps
                peak = float(np.linalg.norm(self.body_rate(grid), axis=1).max())
                if peak <= max_rate * (1 + 1e-6) and (peak >= 0.995 * max_rate
                                                      or self.gain >= 1.0):
                    break
                if peak <= 0:
                    break
                self.gain = min(1.0, self.gain * max_rate / peak * (1 - 1e-4))

    def euler(self, t):
        """(rpy (N,3), drpy (N,3)) [rad, rad/s]."""
        t = np.atleast_1d(np.asarray(t, float))
        tau = np.maximum(t - self.hold, 0.0)
        env, denv = _smooth(tau / self.fade)
        denv = denv / self.fade
        rpy = np.zeros(t.shape + (3,))
        drpy = np.zeros(t.shape + (3,))
        for i, axis in enumerate(('roll', 'pitch', 'yaw')):
            val = np.zeros_like(t)
            dval = np.zeros_like(t)
            for a, f, ph in self.terms[axis]:
                w = 2 * math.pi * f
                val += a * np.sin(w * tau + ph)
                dval += a * w * np.cos(w * tau + ph)
            rpy[..., i] = env * val
            drpy[..., i] = denv * val + env * dval
        for t0, dur, delta in self.turns:
            s, ds = _smooth((tau - t0) / dur)
            rpy[..., 2] += delta * s
            drpy[..., 2] += delta * ds / dur
        drpy[t < self.hold] = 0.0
        return self.gain * rpy, self.gain * drpy

    def rotation(self, t):
        rpy, _ = self.euler(t)
        return euler_to_rot(rpy[..., 0], rpy[..., 1], rpy[..., 2])

    def body_rate(self, t):
        rpy, drpy = self.euler(t)
        return euler_rates_to_body(rpy, drpy)


class CallableProfile(Profile):
    """A user function f(t) -> (roll, pitch, yaw) [rad] (ZYX) or a 3x3 rotation R_profile."""

    def __init__(self, func, name='custom'):
        self.func = func
        self.name = name

    def rotation(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty(t.shape + (3, 3))
        for i, ti in enumerate(t):
            v = np.asarray(self.func(float(ti)), float)
            if v.shape == (3,):
                out[i] = euler_to_rot(*v)
            elif v.shape == (3, 3):
                out[i] = v
            else:
                raise RotationSequenceError('a profile function must return (roll, pitch, yaw) '
                                            f'or a 3x3 matrix, got shape {v.shape}')
        return out


def make_profile(name, duration=10.0, seed=0, hold=0.5):
    """A built-in profile: 'static', 'slow', 'hand' or 'fast' (phases from `seed`).

    - slow: roll/pitch/yaw +-3..4 deg at 0.06-0.2 Hz, body rate <= 5 deg/s;
    - hand: thesis-like hand motion on the gimbal, +-4..9 deg, 0.2-0.8 Hz mixed per axis
      (peak rate ~20-30 deg/s);
    - fast: roll +-~15 deg at 0.5 Hz, pitch and yaw oscillations and two quick yaw turns of
      ~25 deg; scaled so the peak body rate is 60 deg/s.
    All hold still for `hold` s, then fade in (1-2 s).
    """
    d = math.radians
    rng = np.random.default_rng([int(seed), 7])

    def ph():
        return float(rng.uniform(0, 2 * math.pi))

    span = max(duration - hold, 1e-3)
    if name == 'static':
        return EulerProfile('static', hold=hold, t_max=duration)
    if name == 'slow':
        terms = {'roll': [(d(3.0), 0.10, ph()), (d(0.8), 0.21, ph())],
                 'pitch': [(d(3.0), 0.08, ph()), (d(0.8), 0.19, ph())],
                 'yaw': [(d(4.0), 0.06, ph())]}
        return EulerProfile('slow', terms, hold=hold, fade=2.0, max_rate=d(5.0),
                            t_max=duration)
    if name == 'hand':
        terms = {'roll': [(d(6.0), 0.23, ph()), (d(2.5), 0.61, ph())],
                 'pitch': [(d(5.0), 0.31, ph()), (d(2.5), 0.73, ph())],
                 'yaw': [(d(6.0), 0.19, ph()), (d(2.0), 0.47, ph())]}
        return EulerProfile('hand', terms, hold=hold, fade=1.5, t_max=duration)
    if name == 'fast':
        terms = {'roll': [(d(18.0), 0.50, ph())],
                 'pitch': [(d(10.0), 0.37, ph()), (d(3.0), 0.9, ph())],
                 'yaw': [(d(8.0), 0.23, ph())]}
        jit = rng.uniform(-0.05, 0.05, 2) * span
        turns = [(0.35 * span + jit[0], 0.9, d(25.0)), (0.70 * span + jit[1], 0.9, d(-25.0))]
        return EulerProfile('fast', terms, turns, hold=hold, fade=1.0, max_rate=d(60.0),
                            t_max=duration)
    raise RotationSequenceError(f'unknown profile {name!r} (use {", ".join(PROFILES)} '
                                'or a callable)')


# -- lens -----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Pinhole + OpenCV/ROS distortion; D is plumb_bob (5) or rational_polynomial (8)."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    distortion_model: str = 'plumb_bob'

    def camera_info(self):
        """Dict in quad_sim's camera_info form (conversions.camera_info_msg)."""
        k = [float(x) for x in np.asarray(self.K).ravel()]
        p = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0]
        return {'width': int(self.width), 'height': int(self.height),
                'distortion_model': self.distortion_model,
                'd': [float(x) for x in self.D], 'k': k,
                'r': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 'p': p}

    def to_yaml(self, name='rotation_sequence'):
        """The calibration in the ROS camera_calibration format."""
        info = self.camera_info()
        doc = {'image_width': info['width'], 'image_height': info['height'],
               'camera_name': name,
               'camera_matrix': {'rows': 3, 'cols': 3, 'data': info['k']},
               'distortion_model': info['distortion_model'],
               'distortion_coefficients': {'rows': 1, 'cols': len(info['d']),
                                           'data': info['d']},
               'rectification_matrix': {'rows': 3, 'cols': 3, 'data': info['r']},
               'projection_matrix': {'rows': 3, 'cols': 4, 'data': info['p']}}
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)

    def project(self, rays):
        """Pixels (N,2) of camera-frame rays (N,3) (z > 0), with distortion."""
        rays = np.asarray(rays, float).reshape(-1, 3)
        x, y = distort(rays[:, 0] / rays[:, 2], rays[:, 1] / rays[:, 2], self.D)
        return _to_pixels(x, y, self.K)

    def unproject(self, pixels):
        """Normalised rays (N,3) (z = 1) of pixels (N,2), exact inverse of project."""
        x, y = undistort_pixels(np.asarray(pixels, float).reshape(-1, 2), self.K, self.D)
        return np.stack([x, y, np.ones_like(x)], axis=1)


def _normalise_dist(dist, model=None):
    d = np.asarray(dist if dist is not None else np.zeros(5), float).ravel()
    if d.size == 4:
        d = np.append(d, 0.0)  # k1 k2 p1 p2 (EuRoC radial-tangential) -> plumb_bob, k3 = 0
    if model is None:
        model = {5: 'plumb_bob', 8: 'rational_polynomial'}.get(d.size)
    if model not in ('plumb_bob', 'rational_polynomial') \
            or d.size != {'plumb_bob': 5, 'rational_polynomial': 8}[model]:
        raise RotationSequenceError(f'unsupported distortion: {d.size} coefficients, model '
                                    f'{model!r} (plumb_bob 4/5 or rational_polynomial 8)')
    if not np.all(np.isfinite(d)):
        raise RotationSequenceError('distortion coefficients must be finite')
    return d, model


def distort(x, y, D):
    """OpenCV distortion of normalised coordinates (plumb_bob 5 or rational_polynomial 8)."""
    D = [float(v) for v in np.asarray(D, float).ravel()]  # python floats keep x's dtype
    k1, k2, p1, p2, k3 = D[:5]
    k4, k5, k6 = D[5:8] if len(D) >= 8 else (0.0, 0.0, 0.0)
    r2 = x * x + y * y
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if len(D) >= 8:
        radial = num / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    else:
        radial = num
    xy = x * y
    xd = x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * xy
    return xd, yd


def _to_pixels(x, y, K):
    return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)


def undistort_pixels(uv, K, D, newton=5):
    """Normalised undistorted (x, y) of distorted pixels (N,2): OpenCV's iterative solution
    (100 iterations, eps 1e-12), then Newton steps on the exact forward model."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    K = np.asarray(K, float)
    D = np.asarray(D, float)
    # distorted normalised coordinates (the target of the forward model)
    yd = (uv[:, 1] - K[1, 2]) / K[1, 1]
    xd = (uv[:, 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
    if not np.any(D):
        return xd, yd
    init = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D,
                               criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
    x, y = init[:, 0].astype(float), init[:, 1].astype(float)
    bad = ~np.isfinite(x) | ~np.isfinite(y)
    x[bad], y[bad] = xd[bad], yd[bad]
    h = 1e-7
    for _ in range(newton):
        fx, fy = distort(x, y, D)
        ex, ey = fx - xd, fy - yd
        ax, ay = distort(x + h, y, D)
        bx, by = distort(x, y + h, D)
        j11, j21 = (ax - fx) / h, (ay - fy) / h
        j12, j22 = (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        ok = np.abs(det) > 1e-12
        det = np.where(ok, det, 1.0)
        x = x - np.where(ok, (j22 * ex - j12 * ey) / det, 0.0)
        y = y - np.where(ok, (-j21 * ex + j11 * ey) / det, 0.0)
    return x, y


def monotone_radius(D, r_max=20.0):
    """Largest undistorted normalised radius up to which the radial distortion maps radii
    one-to-one (r_d(r) increasing); beyond it a lens model folds back and is meaningless."""
    r = np.linspace(0.0, r_max, 200001)
    radial_only = np.concatenate([np.asarray(D[:2]), [0.0, 0.0], np.asarray(D[4:])])
    rd, _ = distort(r, np.zeros_like(r), radial_only)
    bad = np.nonzero(np.diff(rd) <= 0)[0]
    return float(r[bad[0]]) if bad.size else r_max


# -- the sequence ---------------------------------------------------------------------------
class RotationSequence:
    """A real image re-rendered under known camera rotations, with exact attitude truth.

    source_image: 2-D uint8 (colour is converted to grey); K 3x3; dist plumb_bob k1 k2 p1 p2
    [k3] or rational_polynomial (8) of the source image.
    profile: 'static' | 'slow' | 'hand' | 'fast' | a Profile | a callable f(t) -> (roll,
    pitch, yaw) [rad] or a 3x3 relative body rotation (then `hold` is up to you).
    size: output (w, h); None = source size. If w/W == h/H the source is scaled by that factor
    (K scaled), otherwise centred-cropped (principal point shifted); `scale` forces a scale
    factor before the centred crop.
    distortion: 'keep' (output lens = source lens with the output K) or 'none' (ideal pinhole,
    same K, D = 0).
    noise_std: Gaussian pixel noise [DN]; blur_exposure [s]: motion blur by averaging
    `blur_samples` (None: enough for <= 0.5 px between sub-frames, 2..32) rotation warps
    across the exposure, centred on the frame time. seed: profile phases and noise.
    R_body_cam: camera mounting (default forward camera_optical); R_map_body0: attitude of
    the source view (default identity = level, zero yaw).
    Invalid pixels (source outside the source image) are `fill` (0).
    """

    def __init__(self, source_image, K, dist, profile='hand', duration=10.0, fps=30.0,
                 size=None, distortion='keep', noise_std=2.0, blur_exposure=0.0, seed=0,
                 R_body_cam=None, R_map_body0=None, scale=None, distortion_model=None,
                 blur_samples=None, hold=0.5, fill=0):
        img = np.asarray(source_image)
        if img.ndim == 3 and img.shape[2] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3
                               else cv2.COLOR_BGRA2GRAY)
        if img.ndim != 2 or img.size == 0:
            raise RotationSequenceError(f'source image must be 2-D grey, got shape {img.shape}')
        if img.dtype != np.uint8:
            raise RotationSequenceError(f'source image must be uint8, got {img.dtype}')
        K = np.asarray(K, float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0 \
                or abs(K[1, 0]) + abs(K[2, 0]) + abs(K[2, 1]) > 0 or K[2, 2] != 1:
            raise RotationSequenceError('K must be a 3x3 camera matrix [[fx s cx] [0 fy cy] '
                                        '[0 0 1]] with fx, fy > 0')
        D, model = _normalise_dist(dist, distortion_model)
        if distortion not in ('keep', 'none'):
            raise RotationSequenceError(f"distortion must be 'keep' or 'none', not "
                                        f'{distortion!r}')
        if not (duration > 0 and fps > 0):
            raise RotationSequenceError('duration and fps must be > 0')
        if noise_std < 0 or blur_exposure < 0:
            raise RotationSequenceError('noise_std and blur_exposure must be >= 0')
        if blur_exposure * fps > 1.0 + 1e-9:
            raise RotationSequenceError(f'blur_exposure {blur_exposure} s is longer than the '
                                        f'frame period {1 / fps:.4f} s')
        self.source = img
        self._src = img.astype(np.float32)
        h0, w0 = img.shape
        self.source_camera = CameraModel(w0, h0, K, D, model)
        self.duration = float(duration)
        self.fps = float(fps)
        self.n_frames = max(1, int(round(self.duration * self.fps)))
        self.times = np.arange(self.n_frames) / self.fps
        self.distortion = distortion
        self.noise_std = float(noise_std)
        self.blur_exposure = float(blur_exposure)
        self.blur_samples = blur_samples
        self.seed = int(seed)
        self.fill = float(fill)
        self.R_body_cam = (R_BODY_CAM_FORWARD.copy() if R_body_cam is None
                           else _check_rotation(R_body_cam, 'R_body_cam'))
        self.R_map_body0 = (np.eye(3) if R_map_body0 is None
                            else _check_rotation(R_map_body0, 'R_map_body0'))
        if isinstance(profile, Profile):
            self.profile = profile
        elif callable(profile):
            self.profile = CallableProfile(profile)
        else:
            self.profile = make_profile(profile, self.duration, self.seed, hold)

        self.camera = self._output_camera(size, scale)
        # source lens: radius beyond which its model is not one-to-one (flag as invalid)
        self._r2_limit = monotone_radius(D) ** 2
        # precomputed rays of the output grid (camera k frame, z = 1), float64 (N, 3)
        w, h = self.camera.width, self.camera.height
        uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        grid = np.stack([uu.ravel(), vv.ravel()], axis=1)
        x, y = undistort_pixels(grid, self.camera.K, self.camera.D)
        self._rays = np.stack([x, y, np.ones_like(x)], axis=1)
        self._rays32 = self._rays.astype(np.float32).reshape(h, w, 3)
        # residual of the output-grid undistortion (px), for the record
        back = self.camera.project(self._rays)
        self.undistort_residual_px = float(np.abs(back - grid).max())

    # -- cameras --------------------------------------------------------------------------
    def _output_camera(self, size, scale):
        src = self.source_camera
        W, H = src.width, src.height
        if size is None:
            size = (W, H) if scale is None else (int(round(W * scale)), int(round(H * scale)))
        try:
            w, h = (int(size[0]), int(size[1]))
        except (TypeError, ValueError, IndexError):
            raise RotationSequenceError(f'size must be (width, height), got {size!r}') from None
        if w <= 0 or h <= 0:
            raise RotationSequenceError(f'size must be positive, got {w}x{h}')
        if scale is None:
            scale = w / W if abs(w / W - h / H) < 1e-12 else 1.0
        scale = float(scale)
        if scale <= 0:
            raise RotationSequenceError('scale must be > 0')
        sw, sh = W * scale, H * scale
        if w > round(sw) or h > round(sh):
            raise RotationSequenceError(f'output {w}x{h} is larger than the (scaled) source '
                                        f'{sw:.0f}x{sh:.0f}: give a scale or a smaller size')
        K = src.K.copy()
        K[0, 0] *= scale
        K[0, 1] *= scale
        K[1, 1] *= scale
        # pixel centres at integers: u' + 0.5 = s (u + 0.5)
        K[0, 2] = scale * (K[0, 2] + 0.5) - 0.5
        K[1, 2] = scale * (K[1, 2] + 0.5) - 0.5
        x0, y0 = (int(round(sw)) - w) // 2, (int(round(sh)) - h) // 2
        K[0, 2] -= x0
        K[1, 2] -= y0
        self.crop_offset = (x0, y0)
        self.scale = scale
        if self.distortion == 'keep':
            return CameraModel(w, h, K, src.D.copy(), src.distortion_model)
        return CameraModel(w, h, K, np.zeros(5), 'plumb_bob')

    # -- truth ----------------------------------------------------------------------------
    def truth(self, t):
        """R_map_body (3x3) at time t (array t -> (N,3,3))."""
        r = self.R_map_body0 @ self.profile.rotation(t)
        return r[0] if np.ndim(t) == 0 else r

    def truth_quat(self, t):
        """Quaternion (w, x, y, z) of base_link in map at time t."""
        return rot.from_rotation(self.truth(float(t)))

    def body_rate(self, t):
        """Body angular rate (FLU) [rad/s] at t (array t -> (N,3))."""
        w = self.profile.body_rate(t)
        return w[0] if np.ndim(t) == 0 else w

    def R_map_cam(self, t):
        return self.truth(float(t)) @ self.R_body_cam

    def R_cam0_camk(self, t):
        """Rotation taking camera-k vectors to camera 0 (source camera) coordinates."""
        rc0 = self.R_map_body0 @ self.R_body_cam
        return rc0.T @ self.R_map_cam(t)

    # -- imaging --------------------------------------------------------------------------
    def maps(self, R_cam0_camk):
        """Source pixel coordinates (map_x, map_y float32 HxW) and the valid mask (bool HxW)
        of every output pixel for a camera rotation R_cam0_camk.

        Computed in float32 (~1e-4 px; cv2.remap itself quantises to 1/32 px)."""
        d0 = cv2.transform(self._rays32, np.asarray(R_cam0_camk, np.float32))
        x, y, z = cv2.split(d0)
        front = z > 1e-6
        z[~front] = 1.0
        np.divide(1.0, z, out=z)
        x *= z
        y *= z
        ok = front & (x * x + y * y < self._r2_limit)
        src = self.source_camera
        xd, yd = distort(x, y, src.D)
        k = [float(v) for v in src.K.ravel()]
        u = xd * k[0] + k[2]
        if k[1]:
            u += yd * k[1]
        v = yd * k[4] + k[5]
        # valid: inside the source pixels' area [-0.5, W - 0.5] x [-0.5, H - 0.5]; the outer
        # half pixel is sampled from the edge pixel (clamped), the rest is bilinear
        ok &= (u >= -0.5) & (u <= src.width - 0.5) & (v >= -0.5) & (v <= src.height - 0.5)
        np.clip(u, 0.0, src.width - 1, out=u)
        np.clip(v, 0.0, src.height - 1, out=v)
        u[~ok] = -10.0
        v[~ok] = -10.0
        return u, v, ok

    def warp(self, R_cam0_camk):
        """(float32 image, valid mask) of the source seen after the rotation; no noise."""
        mx, my, ok = self.maps(R_cam0_camk)
        img = cv2.remap(self._src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=self.fill)
        return img, ok

    def _n_blur(self, t):
        e = self.blur_exposure
        if self.blur_samples is not None:
            return max(1, int(self.blur_samples))
        sweep = angle_between(self.truth(t - e / 2), self.truth(t + e / 2))
        f = max(self.camera.K[0, 0], self.camera.K[1, 1])
        return int(min(32, max(2, math.ceil(sweep * f / 0.5) + 1)))

    def render(self, t):
        """(float32 image, valid mask) at time t, with motion blur, without noise."""
        t = float(t)
        e = self.blur_exposure
        if e <= 0:
            return self.warp(self.R_cam0_camk(t))
        n = self._n_blur(t)
        acc = None
        mask = None
        for i in range(n):
            ti = t - e / 2 + e * (i + 0.5) / n
            img, ok = self.warp(self.R_cam0_camk(ti))
            acc = img if acc is None else acc + img
            mask = ok if mask is None else mask & ok
        return acc / n, mask

    def image(self, t, index=0):
        """(uint8 image, valid mask) at time t; noise from (seed, index)."""
        img, ok = self.render(t)
        if self.noise_std > 0:
            rng = np.random.default_rng([self.seed, 1, int(index)])
            noise = rng.standard_normal(img.shape, dtype=np.float32)
            img = img + np.float32(self.noise_std) * noise
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        out[~ok] = int(np.clip(round(self.fill), 0, 255))
        return out, ok

    def frame(self, k):
        """(t, uint8 image, R_map_body, valid mask) of frame k (t = k / fps)."""
        t = float(self.times[k])
        img, ok = self.image(t, k)
        return t, img, self.truth(t), ok

    def frames(self, with_mask=False):
        """Yield (t, image uint8 HxW, R_map_body 3x3) [+ valid mask] for every frame."""
        for k in range(self.n_frames):
            t, img, r, ok = self.frame(k)
            yield (t, img, r, ok) if with_mask else (t, img, r)

    def __len__(self):
        return self.n_frames

    # -- IMU ------------------------------------------------------------------------------
    def imu(self, rate=200.0, gyro_noise=0.0, accel_noise=0.0, gyro_bias=None,
            accel_bias=None, g=G, seed=None):
        """(t (N,), gyro (N,3) rad/s, accel (N,3) m/s^2) on [0, duration] at `rate`.

        gyro = body rate of the truth (exact) + bias + white noise (std per sample);
        accel = specific force of a still vehicle R_map_body^T [0, 0, g] + bias + noise.
        """
        if rate <= 0:
            raise RotationSequenceError('IMU rate must be > 0')
        n = int(math.floor(self.duration * rate + 1e-9)) + 1
        t = np.arange(n) / float(rate)
        gyro = self.profile.body_rate(t).copy()
        rot = self.truth(t)
        accel = np.einsum('nji,j->ni', rot, np.array([0.0, 0.0, g]))
        rng = np.random.default_rng([self.seed if seed is None else int(seed), 2])
        if gyro_bias is not None:
            gyro += np.asarray(gyro_bias, float)
        if accel_bias is not None:
            accel += np.asarray(accel_bias, float)
        if gyro_noise > 0:
            gyro += rng.normal(0.0, gyro_noise, gyro.shape)
        if accel_noise > 0:
            accel += rng.normal(0.0, accel_noise, accel.shape)
        return t, gyro, accel


# -- sources --------------------------------------------------------------------------------
def load_calibration(path):
    """(K, D, distortion model, width, height) from a ROS camera_calibration YAML or an EuRoC
    sensor.yaml (pinhole, radial-tangential)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise RotationSequenceError(f'{path}: no such calibration file')
    try:
        text = '\n'.join(line for line in path.read_text().splitlines()
                         if not line.startswith('%'))  # OpenCV's '%YAML:1.0' directive
        doc = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise RotationSequenceError(f'{path}: unreadable calibration: '
                                    f'{str(exc).splitlines()[0]}') from None
    if not isinstance(doc, dict):
        raise RotationSequenceError(f'{path}: not a calibration file')
    try:
        if 'camera_matrix' in doc:
            K = np.array(doc['camera_matrix']['data'], float).reshape(3, 3)
            D = np.array(doc.get('distortion_coefficients', {}).get('data', []) or [0.0] * 5,
                         float)
            model = str(doc.get('distortion_model', 'plumb_bob'))
            size = int(doc['image_width']), int(doc['image_height'])
        elif 'intrinsics' in doc:
            if str(doc.get('camera_model', 'pinhole')) != 'pinhole':
                raise RotationSequenceError(f'{path}: camera_model {doc["camera_model"]!r} '
                                            'is not pinhole')
            if str(doc.get('distortion_model', 'radial-tangential')) != 'radial-tangential':
                raise RotationSequenceError(f'{path}: distortion_model '
                                            f'{doc["distortion_model"]!r} is not '
                                            'radial-tangential')
            fu, fv, cu, cv = (float(v) for v in doc['intrinsics'])
            K = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
            D = np.array(doc.get('distortion_coefficients', [0.0] * 4), float)
            model = 'plumb_bob'
            size = int(doc['resolution'][0]), int(doc['resolution'][1])
        else:
            raise RotationSequenceError(f'{path}: neither a camera_calibration YAML '
                                        '(camera_matrix) nor an EuRoC sensor.yaml (intrinsics)')
    except RotationSequenceError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise RotationSequenceError(f'{path}: bad calibration: {type(exc).__name__}: '
                                    f'{str(exc).splitlines()[0] if str(exc) else ""}') from None
    if model == 'plumb_bob' and D.size == 4:
        D = np.append(D, 0.0)
    try:
        D, model = _normalise_dist(D, model)
    except RotationSequenceError as exc:
        raise RotationSequenceError(f'{path}: {exc}') from None
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise RotationSequenceError(f'{path}: bad camera matrix')
    return K, D, model, size


def read_image(path):
    """2-D uint8 grey image from a file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise RotationSequenceError(f'{path}: no such image')
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise RotationSequenceError(f'{path}: not a readable image')
    return img


_IMAGE_EXT = ('.png', '.pgm', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.ppm')


def _frame_of(folder, index):
    files = sorted(p for p in pathlib.Path(folder).iterdir() if p.suffix.lower() in _IMAGE_EXT)
    if not files:
        raise RotationSequenceError(f'{folder}: no image files')
    if not -len(files) <= index < len(files):
        raise RotationSequenceError(f'{folder}: index {index} out of range (0..{len(files) - 1})')
    return files[index]


def find_calibration(source):
    """camera.yaml / sensor.yaml next to an image or folder (or one level up)."""
    p = pathlib.Path(source)
    base = p.parent if p.is_file() else p
    for d in (base, base.parent):
        for name in ('camera.yaml', 'sensor.yaml', 'camera_info.yaml'):
            if (d / name).is_file():
                return d / name
    return None


def load_source(source, calibration=None, index=0):
    """(image, K, D, distortion model) from an image file or a folder of frames (frame
    `index` in name order) and a calibration file (default: found next to the source)."""
    p = pathlib.Path(source)
    if not p.exists():
        raise RotationSequenceError(f'{p}: no such image or folder')
    image_path = _frame_of(p, int(index)) if p.is_dir() else p
    cal = calibration or find_calibration(p)
    if cal is None:
        raise RotationSequenceError(f'{p}: no calibration given and no camera.yaml/sensor.yaml '
                                    'next to it')
    K, D, model, (w, h) = load_calibration(cal)
    img = read_image(image_path)
    if (img.shape[1], img.shape[0]) != (w, h):
        raise RotationSequenceError(f'{image_path}: image is {img.shape[1]}x{img.shape[0]} but '
                                    f'the calibration {cal} is for {w}x{h}')
    return img, K, D, model


def _shared_data():
    """The project's shared data folder: $QUAD_SHARED_DATA, else ../shared/data beside the
    workspace this module's source lives in."""
    env = os.environ.get('QUAD_SHARED_DATA')
    if env:
        return pathlib.Path(env)
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'src' / 'quad_sim').is_dir():
            return parent.parent / 'shared' / 'data'
    return here.parents[3] / 'shared' / 'data'


DESK = _shared_data() / 'monoslam_desk'
EUROC = _shared_data() / 'euroc_v101_micro'


def load_desk(path=DESK, index=0):
    """(image 240x320 uint8, K, D rational_polynomial (8)) of MonoSLAM desk frame `index`."""
    p = pathlib.Path(path)
    frames = p / 'frames' if (p / 'frames').is_dir() else p
    img, K, D, _ = load_source(frames, find_calibration(frames), index)
    return img, K, D


def load_euroc_cam0(path=EUROC, index=0):
    """(image 480x752 uint8, K, D plumb_bob (5, k3 = 0)) of EuRoC cam0 frame `index`; path is
    the dataset root (with mav0/cam0), mav0, cam0 or cam0/data."""
    p = pathlib.Path(path)
    for cand in (p / 'mav0' / 'cam0', p / 'cam0', p, p.parent):
        if (cand / 'sensor.yaml').is_file() and (cand / 'data').is_dir():
            img, K, D, _ = load_source(cand / 'data', cand / 'sensor.yaml', index)
            return img, K, D
    raise RotationSequenceError(f'{p}: no EuRoC cam0 (sensor.yaml + data/) found')


# -- writing: rosbag2 bag or folder ---------------------------------------------------------
def _ns(start_ns, t):
    return int(start_ns) + int(round(float(t) * 1e9))


def _fmt_ns(ns):
    return f'{int(ns) // 1_000_000_000}.{int(ns) % 1_000_000_000:09d}'


def _progress(label, k, n, quiet):
    if not quiet and ((k + 1) % 100 == 0 or k + 1 == n):
        sys.stderr.write(f'[rotation_sequence] {label} {k + 1}/{n}\n')


def write_bag(seq, out, start_time=1000.0, imu_rate=200.0, imu_kw=None, storage='mcap',
              compress=False, quiet=True):
    """Write the sequence as a rosbag2 bag on the contract's topics; returns {topic: count}.

    Header stamps = start_time + t; bag time = header stamp. /sim/ground_truth at the IMU
    rate (pose of base_link in map, zero position, twist = body rate)."""
    from .bag import messages
    from .bag.messages import ORDER, TOPIC_IMAGE, TOPIC_IMU, TOPIC_INFO, TOPIC_TRUTH

    imu_kw = dict(imu_kw or {})
    gyro_var = float(imu_kw.get('gyro_noise', 0.0)) ** 2
    accel_var = float(imu_kw.get('accel_noise', 0.0)) ** 2
    t_imu, gyro, accel = seq.imu(rate=imu_rate, **imu_kw)
    w_true = seq.body_rate(t_imu)
    R_true = seq.truth(t_imu)
    start_ns = int(round(float(start_time) * 1e9))
    events = [(_ns(start_ns, t), ORDER[TOPIC_IMU], TOPIC_IMU, j) for j, t in enumerate(t_imu)]
    events += [(_ns(start_ns, t), ORDER[TOPIC_TRUTH], TOPIC_TRUTH, j)
               for j, t in enumerate(t_imu)]
    for k, t in enumerate(seq.times):
        ns = _ns(start_ns, t)
        events += [(ns, ORDER[TOPIC_INFO], TOPIC_INFO, k),
                   (ns, ORDER[TOPIC_IMAGE], TOPIC_IMAGE, k)]
    events = [(ns, topic, i) for ns, _, topic, i in sorted(events)]
    info = seq.camera.camera_info()
    zero = (0.0, 0.0, 0.0)

    def build(msgs, ns, topic, i):
        if topic == TOPIC_IMU:
            return msgs.imu(ns, gyro[i], accel[i], gyro_var, accel_var)
        if topic == TOPIC_TRUTH:
            return msgs.odometry(ns, zero, rot.from_rotation(R_true[i]), zero, w_true[i])
        if topic == TOPIC_INFO:
            return msgs.camera_info(ns, info)
        _progress('frame', i, seq.n_frames, quiet)
        return msgs.image(ns, seq.frame(i)[1])

    return messages.write_bag(pathlib.Path(out), (TOPIC_IMU, TOPIC_INFO, TOPIC_IMAGE,
                                                  TOPIC_TRUTH), events, build, storage, compress)


def write_folder(seq, out, start_time=1000.0, imu_rate=200.0, imu_kw=None, masks=False,
                 quiet=True):
    """Write frames/<stamp>.png, camera.yaml (camera_calibration format), truth.tum
    (t tx ty tz qx qy qz qw at the frame stamps), imu.csv (t, gyro, accel) into `out`;
    with `masks`, masks/<stamp>.png (255 = valid). Returns the number of frames."""
    out = pathlib.Path(out)
    (out / 'frames').mkdir(parents=True, exist_ok=True)
    if masks:
        (out / 'masks').mkdir(exist_ok=True)
    start_ns = int(round(float(start_time) * 1e9))
    (out / 'camera.yaml').write_text(seq.camera.to_yaml())
    lines = ['# timestamp tx ty tz qx qy qz qw  (base_link in map; rotation_sequence truth)']
    for k in range(seq.n_frames):
        t, img, R, ok = seq.frame(k)
        name = _fmt_ns(_ns(start_ns, t))
        if not cv2.imwrite(str(out / 'frames' / f'{name}.png'), img):
            raise OSError(f'{out / "frames"}: cannot write {name}.png')
        if masks:
            cv2.imwrite(str(out / 'masks' / f'{name}.png'), ok.astype(np.uint8) * 255)
        q = rot.to_xyzw(rot.from_rotation(R))        # TUM: qx qy qz qw
        lines.append(f'{name} 0 0 0 {q[0]:.12f} {q[1]:.12f} {q[2]:.12f} {q[3]:.12f}')
        _progress('frame', k, seq.n_frames, quiet)
    (out / 'truth.tum').write_text('\n'.join(lines) + '\n')
    t_imu, gyro, accel = seq.imu(rate=imu_rate, **dict(imu_kw or {}))
    rows = ['# timestamp [s], gyro x y z [rad/s] (FLU), accel x y z [m/s^2] (specific force)']
    rows += [f'{_fmt_ns(_ns(start_ns, t))},' + ','.join(f'{v:.12g}' for v in (*g, *a))
             for t, g, a in zip(t_imu, gyro, accel)]
    (out / 'imu.csv').write_text('\n'.join(rows) + '\n')
    return seq.n_frames


# -- command line ---------------------------------------------------------------------------
_USAGE_DOC = """rotation_sequence: a real frame re-rendered under known rotations, exact truth.

    rotation_sequence --source IMAGE|FOLDER|desk|euroc [--calibration YAML] [--index N]
                      [--profile static|slow|hand|fast] [--duration S] [--fps HZ]
                      [--size WxH] [--scale S] [--distortion keep|none] [--noise DN]
                      [--blur EXPOSURE_S] [--seed N] (-o BAG_DIR | --folder DIR)

--source desk / euroc are the shared data sets ($QUAD_SHARED_DATA, else ../shared/data beside
the workspace). The calibration is a
ROS camera_calibration YAML or an EuRoC sensor.yaml (default: camera.yaml / sensor.yaml next
to the source). -o writes a rosbag2 bag (/camera/image_raw, /camera/camera_info,
/imu/data_raw, /sim/ground_truth; stamps from --start-time), --folder writes PNG frames named
by stamp, camera.yaml, truth.tum and imu.csv.
"""


def _size(text):
    try:
        w, h = text.lower().split('x')
        w, h = int(w), int(h)
    except ValueError:
        raise ValueError(f'size {text!r} is not WxH') from None
    if w <= 0 or h <= 0:
        raise ValueError(f'size {text!r} must be positive')
    return w, h


def _vec3(text):
    v = [float(x) for x in text.replace(',', ' ').split()]
    if len(v) != 3:
        raise ValueError(f'{text!r} is not 3 numbers')
    return v


def parse_args(argv):
    import argparse
    p = argparse.ArgumentParser(prog='rotation_sequence', description=_USAGE_DOC.split('\n')[0],
                                epilog=_USAGE_DOC.split('\n', 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--source', required=True,
                   help='image file, folder of frames, or desk / euroc (the shared data)')
    p.add_argument('--calibration', help='camera_calibration YAML or EuRoC sensor.yaml')
    p.add_argument('--index', type=int, default=0, help='frame of a folder (name order)')
    p.add_argument('--profile', default='hand', choices=PROFILES)
    p.add_argument('--duration', type=float, default=10.0, help='[s]')
    p.add_argument('--fps', type=float, default=30.0, help='[Hz]')
    p.add_argument('--hold', type=float, default=0.5, help='still at the start [s]')
    p.add_argument('--size', type=_size, help='output WxH (default: the source size; a '
                                              'multiple scales, smaller crops centred)')
    p.add_argument('--scale', type=float, help='scale the source by S before the crop')
    p.add_argument('--distortion', default='keep', choices=['keep', 'none'])
    p.add_argument('--noise', type=float, default=2.0, help='pixel noise std [DN]')
    p.add_argument('--blur', type=float, default=0.0, help='exposure for motion blur [s]')
    p.add_argument('--blur-samples', type=int, help='sub-exposure warps (default: auto)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--imu-rate', type=float, default=200.0, help='[Hz]')
    p.add_argument('--gyro-noise', type=float, default=0.0, help='std per sample [rad/s]')
    p.add_argument('--accel-noise', type=float, default=0.0, help='std per sample [m/s^2]')
    p.add_argument('--gyro-bias', type=_vec3, help='"bx,by,bz" [rad/s]')
    p.add_argument('--start-time', type=float, default=1000.0,
                   help='stamp of t = 0 [s] (> 0: a zero stamp means "unset")')
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument('-o', '--output', help='bag directory to create')
    out.add_argument('--folder', help='folder to create (frames/, camera.yaml, truth.tum)')
    p.add_argument('-s', '--storage', default='mcap', choices=['mcap', 'sqlite3'])
    p.add_argument('--zstd', action='store_true', help='zstd-compressed MCAP chunks')
    p.add_argument('--masks', action='store_true', help='--folder: also write valid masks')
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    args = p.parse_args(argv)
    if args.zstd and args.storage != 'mcap':
        p.error('--zstd needs --storage mcap')
    if not args.start_time > 0:
        p.error('--start-time must be > 0')
    for name in ('duration', 'fps', 'imu_rate'):
        if not getattr(args, name) > 0:
            p.error(f'--{name.replace("_", "-")} must be > 0')
    if args.hold < 0 or args.noise < 0 or args.blur < 0:
        p.error('--hold, --noise and --blur must be >= 0')
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    out = pathlib.Path(args.output or args.folder)
    if out.exists():
        print(f'rotation_sequence: {out}: exists already, not overwriting', file=sys.stderr)
        return 1
    try:
        if args.source in ('desk', 'euroc'):
            loader = load_desk if args.source == 'desk' else load_euroc_cam0
            img, K, D = loader(index=args.index)
        else:
            img, K, D, _ = load_source(args.source, args.calibration, args.index)
        seq = RotationSequence(img, K, D, profile=args.profile, duration=args.duration,
                               fps=args.fps, size=args.size, scale=args.scale,
                               distortion=args.distortion, noise_std=args.noise,
                               blur_exposure=args.blur, blur_samples=args.blur_samples,
                               seed=args.seed, hold=args.hold)
        imu_kw = {'gyro_noise': args.gyro_noise, 'accel_noise': args.accel_noise,
                  'gyro_bias': args.gyro_bias}
        if args.output:
            from .bag.common import BagError
            try:
                counts = write_bag(seq, out, args.start_time, args.imu_rate, imu_kw,
                                   args.storage, args.zstd, quiet=args.quiet)
            except BagError as exc:
                raise RotationSequenceError(str(exc)) from None
            what = ', '.join(f'{t} {n}' for t, n in counts.items())
        else:
            n = write_folder(seq, out, args.start_time, args.imu_rate, imu_kw, args.masks,
                             quiet=args.quiet)
            what = f'{n} frames, camera.yaml, truth.tum, imu.csv'
    except RotationSequenceError as exc:
        print(f'rotation_sequence: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'rotation_sequence: {getattr(exc, "filename", None) or out}: '
              f'{exc.strerror or exc}', file=sys.stderr)
        return 1
    cam = seq.camera
    rates = np.degrees(np.linalg.norm(seq.body_rate(np.linspace(0, seq.duration, 2001)),
                                      axis=1))
    print(f'rotation_sequence: wrote {out}: {what}; {cam.width}x{cam.height} '
          f'{cam.distortion_model}, profile {seq.profile.name}, peak rate {rates.max():.1f} '
          f'deg/s, stamps from {args.start_time:.3f} s')
    if cam.distortion_model != 'plumb_bob':
        print(f'rotation_sequence: note: camera_info distortion_model is '
              f'{cam.distortion_model} (the source lens); --distortion none gives plumb_bob')
    return 0


if __name__ == '__main__':
    sys.exit(main())
