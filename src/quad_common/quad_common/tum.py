"""The TUM RGB-D benchmark's folder layout (Sturm et al., IROS 2012), read without ROS.

A sequence folder holds `rgb.txt` (`stamp path` per frame, paths relative to the folder),
`groundtruth.txt` (`t tx ty tz qx qy qz qw`: the colour camera's optical centre in the
motion-capture world, camera optical axes), optionally `accelerometer.txt` (`t ax ay az`,
m/s²) and `depth.txt`. Lines starting with '#' are comments. Quaternions are returned
w-first (quad_common.rotations), converted here at the boundary. Stamps are given both as
float seconds and as exact integer nanoseconds of the text (`*_ns`).
"""
from dataclasses import dataclass
import decimal
import os

import numpy as np

from . import rotations as rot

# The benchmark's published intrinsics of the Freiburg cameras (plumb_bob, colour images not
# undistorted); fx fy cx cy and k1 k2 p1 p2 k3.
FREIBURG = {
    'freiburg1': ((517.306408, 516.469215, 318.643040, 255.313989),
                  (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)),
    'freiburg2': ((520.908620, 521.007327, 325.141442, 249.701764),
                  (0.231222, -0.784899, -0.003257, -0.000105, 0.917205)),
    'freiburg3': ((535.4, 539.2, 320.1, 247.6), (0.0, 0.0, 0.0, 0.0, 0.0)),
}

# The Kinect's accelerometer axes in the colour camera's optical frame (v_cam = R v_accel):
# the camera's axes turned 180° about z (accelerometer x left, y up, z forward). On
# freiburg1_rpy the specific force rotated by it and by the truth points up in the
# motion-capture world within 4.6° (median over the sequence).
R_CAM_ACCEL_KINECT = np.diag([-1.0, -1.0, 1.0])


class TumError(ValueError):
    """A TUM folder that cannot be read: the message names the file and the line."""


@dataclass
class TumSequence:
    folder: str
    frame_t: np.ndarray        # frame stamps (N,) [s]
    frame_paths: list          # absolute image paths (N)
    truth_t: np.ndarray        # truth stamps (M,) [s]; empty without groundtruth.txt
    truth_p: np.ndarray        # camera positions in the mocap world (M×3) [m]
    truth_q: np.ndarray        # camera attitude in the mocap world, w-first (M×4)
    accel_t: np.ndarray        # accelerometer stamps (L,) [s]; empty without the file
    accel: np.ndarray          # accelerometer samples (L×3) [m/s²], the sensor's own axes
    frame_ns: np.ndarray = None    # the same stamps as exact integer ns (int64)
    truth_ns: np.ndarray = None
    accel_ns: np.ndarray = None

    def truth_at(self, t):
        """Truth attitudes (w-first, K×4) slerped at the stamps t; NaN outside the truth."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.full((len(t), 4), np.nan)
        if len(self.truth_t) < 2:
            return out
        inside = (t >= self.truth_t[0]) & (t <= self.truth_t[-1])
        if inside.any():
            out[inside] = rot.slerp_many(self.truth_t, self.truth_q, t[inside])
        return out


def _ns(tok):
    """Exact integer ns of a decimal seconds token; None if it is not a number."""
    try:
        d = decimal.Decimal(tok)
    except decimal.InvalidOperation:
        return None
    if not d.is_finite():
        return None
    return int((d * 1_000_000_000).to_integral_value())


def _lines(path):
    """(line number, stripped text) of the data lines of a text file (comments skipped)."""
    try:
        with open(path) as fh:
            text = fh.read()
    except UnicodeDecodeError:
        raise TumError(f'{path}: not a text file') from None
    except OSError as exc:
        raise TumError(f'{path}: unreadable: {exc.strerror or exc}') from None
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith('#'):
            yield n, s


def _check_increasing(ns, lines, path):
    bad = np.flatnonzero(np.diff(ns) <= 0)
    if len(bad):
        raise TumError(f'{path}:{lines[bad[0] + 1]}: time stamp not after the previous one')


def _table(path, ncols, required=True):
    """(rows, stamps ns, line numbers) of a whitespace table of ncols numbers, the first a
    stamp in s (comments skipped); stamps must increase."""
    if not os.path.exists(path):
        if required:
            raise TumError(f'{path}: missing')
        return np.zeros((0, ncols)), np.zeros(0, np.int64), []
    rows, ns, where = [], [], []
    for n, s in _lines(path):
        parts = s.split()
        try:
            vals = [float(v) for v in parts[:ncols]]
        except ValueError:
            raise TumError(f'{path}:{n}: not {ncols} numbers: {s[:60]!r}') from None
        if len(vals) < ncols or not np.all(np.isfinite(vals)):
            raise TumError(f'{path}:{n}: expected {ncols} finite numbers: {s[:60]!r}')
        rows.append(vals)
        ns.append(_ns(parts[0]))
        where.append(n)
    ns = np.asarray(ns, np.int64)
    _check_increasing(ns, where, path)
    return np.asarray(rows, float).reshape(-1, ncols), ns, where


def _frames(folder, listing='rgb.txt'):
    path = os.path.join(folder, listing)
    if not os.path.exists(path):
        raise TumError(f'{path}: missing (not a TUM RGB-D folder)')
    ts, ns, paths, where = [], [], [], []
    for n, s in _lines(path):
        parts = s.split()
        stamp = _ns(parts[0])
        if stamp is None or len(parts) < 2:
            raise TumError(f'{path}:{n}: expected "stamp path": {s[:60]!r}')
        ts.append(float(parts[0]))
        ns.append(stamp)
        where.append(n)
        paths.append(os.path.join(folder, parts[1]))
    ns = np.asarray(ns, np.int64)
    _check_increasing(ns, where, path)
    return np.asarray(ts, float), paths, ns


def load(folder):
    """Read a TUM RGB-D sequence folder (images are not loaded: see frame_paths)."""
    folder = os.path.abspath(folder)
    if not os.path.isdir(folder):
        raise TumError(f'{folder}: no such folder')
    t, paths, frame_ns = _frames(folder)
    gt_path = os.path.join(folder, 'groundtruth.txt')
    gt, truth_ns, gt_lines = _table(gt_path, 8, required=False)
    q = rot.many_from_xyzw(gt[:, 4:8]) if len(gt) else np.zeros((0, 4))
    if len(q):
        n = np.linalg.norm(q, axis=1)
        bad = np.flatnonzero(np.abs(n - 1.0) > 0.01)
        if len(bad):
            raise TumError(f'{gt_path}:{gt_lines[bad[0]]}: quaternion norm {n[bad[0]]:.3f} '
                           'is not 1')
        q = q / n[:, None]
        # one hemisphere, so that slerp between neighbours takes the short way
        flips = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
        q[1:] *= flips[:, None]
    acc, accel_ns, _ = _table(os.path.join(folder, 'accelerometer.txt'), 4, required=False)
    return TumSequence(folder, t, paths, gt[:, 0].copy(), gt[:, 1:4].copy(), q,
                       acc[:, 0].copy(), acc[:, 1:4].copy(), frame_ns, truth_ns, accel_ns)


@dataclass
class SyntheticGyro:
    """A MEMS gyro's errors, for a gyro synthesised from a motion-capture truth."""
    rate_hz: float = 200.0          # sample rate [Hz]
    noise_density: float = 1.7e-4   # white noise [rad/s/√Hz] (EuRoC's ADIS16448: 1.7e-4)
    bias_dps: float = 0.5           # constant bias magnitude, random direction [°/s]
    bias_walk: float = 2e-5         # bias random walk [rad/s²/√Hz] (ADIS16448: 1.9e-5)
    offset_s: float = 0.004         # the gyro's clock runs this much behind the truth's [s]
    seed: int = 0


TRUTH_RATE_H = 0.01     # half-width of the central difference of truth_rates [s]


def truth_rates(t_q, q, t, h=TRUTH_RATE_H):
    """Angular rate in the moving frame (K×3) [rad/s] of the attitudes q (w-first, at
    stamps t_q) at the stamps t: central difference of the slerped truth over ±h [s]."""
    t = np.asarray(t, float)
    qa = rot.slerp_many(t_q, q, t - h)
    qb = rot.slerp_many(t_q, q, t + h)
    d = rot.mul_many(rot.conj_many(qa), qb)
    d[d[:, 0] < 0] *= -1.0
    s = np.linalg.norm(d[:, 1:], axis=1)
    ang = 2.0 * np.arctan2(s, d[:, 0])
    axis = d[:, 1:] / np.maximum(s, 1e-15)[:, None]
    return axis * (ang / (2.0 * h))[:, None]


def gyro_span(seq, spec=SyntheticGyro()):
    """[t0, t1] [s]: the stamps at which a synthetic gyro of spec sees only the truth (its
    difference window and clock offset inside the truth's span)."""
    margin = max(0.02, TRUTH_RATE_H + abs(spec.offset_s))
    return seq.truth_t[0] + margin, seq.truth_t[-1] - margin


def synthesize_gyro(seq, spec=SyntheticGyro(), R_out_cam=np.eye(3), t=None):
    """(stamps (K,), rates (K×3) [rad/s], bias (3,) [rad/s]) of a gyro on the camera, axes
    R_out_cam · camera optical: the truth's rate at each stamp + spec.offset_s, plus a
    constant bias, a bias random walk and white noise (seeded: the same spec gives the same
    samples). Stamps: t [s] if given (inside gyro_span), else every 1 / spec.rate_hz over
    gyro_span."""
    if len(seq.truth_t) < 3:
        raise TumError(f'{seq.folder}: a synthetic gyro needs groundtruth.txt')
    if not spec.rate_hz > 0:
        raise TumError(f'synthetic gyro: rate {spec.rate_hz} Hz must be > 0')
    rng = np.random.default_rng(spec.seed)
    dt = 1.0 / spec.rate_hz
    lo, hi = gyro_span(seq, spec)
    if t is None:
        t = np.arange(lo, hi, dt)
    else:
        t = np.asarray(t, float)
        if len(t) and (t[0] < lo or t[-1] > hi):
            raise TumError(f'{seq.folder}: synthetic gyro stamps {t[0]:.3f}..{t[-1]:.3f} s '
                           f'outside the truth ({lo:.3f}..{hi:.3f} s)')
    w = truth_rates(seq.truth_t, seq.truth_q, t + spec.offset_s)
    b0 = rng.normal(size=3)
    b0 *= np.radians(spec.bias_dps) / np.linalg.norm(b0)
    walk = np.cumsum(rng.normal(size=(len(t), 3)) * spec.bias_walk * np.sqrt(dt), axis=0)
    noise = rng.normal(size=(len(t), 3)) * spec.noise_density / np.sqrt(dt)
    w_meas = w + b0 + walk + noise
    return t, w_meas @ np.asarray(R_out_cam).T, np.asarray(R_out_cam) @ b0


def camera_for(name):
    """((fx, fy, cx, cy), (k1, k2, p1, p2, k3)) of a Freiburg camera, by name or by a
    sequence name containing it (rgbd_dataset_freiburg1_rpy → freiburg1, tum_fr2_desk →
    freiburg2; case ignored); None if unknown."""
    name = str(name).lower()
    for key, val in FREIBURG.items():
        if key in name or key.replace('freiburg', 'fr') in name:
            return val
    return None
