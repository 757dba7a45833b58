"""Pure numerics of the flight evaluation (numpy and quad_common.rotations only).

Attitudes are quaternions (w, x, y, z; quad_common.rotations) of base_link (FLU) in map (ENU);
Euler angles are the Z-Y-X (yaw, pitch, roll) angles the thesis reports. Errors are
estimate − reference, per axis, wrapped to ±180°.
"""
from dataclasses import dataclass

import numpy as np
from quad_common import relative_attitude as rel
from quad_common import rotations as rot

AXES = ('roll', 'pitch', 'yaw')


@dataclass
class Series:
    """Attitude samples: t [s], q (N, 4) w x y z."""

    t: np.ndarray
    q: np.ndarray

    def __post_init__(self):
        self.t = np.asarray(self.t, float)
        self.q = np.asarray(self.q, float).reshape(-1, 4)
        order = np.argsort(self.t, kind='stable')
        self.t, self.q = self.t[order], self.q[order]
        # Drop repeated stamps (interpolation needs strictly increasing times).
        keep = np.concatenate([[True], np.diff(self.t) > 0]) if len(self.t) else []
        self.t, self.q = self.t[keep], self.q[keep]

    def __len__(self):
        return len(self.t)

    def euler_deg(self):
        return quat_to_euler_deg(self.q)


def quat_to_euler_deg(q):
    """(N, 4) w x y z → (N, 3) roll, pitch, yaw [deg] (Z-Y-X convention)."""
    return np.degrees(rot.to_euler_rpy_many(q))


def euler_deg_to_quat(e):
    """(N, 3) roll, pitch, yaw [deg] → (N, 4) w x y z."""
    return rot.from_euler_rpy_many(np.radians(np.asarray(e, float)))


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def interpolate(ref: Series, t):
    """Reference attitude at times t (slerp); returns (mask of t inside ref's span, q)."""
    t = np.asarray(t, float)
    inside = (t >= ref.t[0]) & (t <= ref.t[-1]) if len(ref) >= 2 else np.zeros(len(t), bool)
    if not inside.any():
        return inside, np.zeros((0, 4))
    return inside, rot.slerp_many(ref.t, ref.q, t[inside])


def mean_rotation(qs):
    """Chordal L2 mean of unit quaternions (N, 4): the eigenvector of Σ q qᵀ with the largest
    eigenvalue (Markley et al. 2007), w >= 0."""
    qs = np.asarray(qs, float).reshape(-1, 4)
    _, vecs = np.linalg.eigh(qs.T @ qs)
    return rot.canonical(vecs[:, -1])


def attitude_errors(est: Series, ref: Series, t_min=None, t_max=None):
    """Per-axis Euler errors est − ref [deg] at est's stamps: (t, (N, 3) errors)."""
    sel = np.ones(len(est), bool)
    if t_min is not None:
        sel &= est.t >= t_min
    if t_max is not None:
        sel &= est.t <= t_max
    t = est.t[sel]
    inside, q_ref = interpolate(ref, t)
    e_est = quat_to_euler_deg(est.q[sel][inside])
    e_ref = quat_to_euler_deg(q_ref)
    return t[inside], wrap_deg(e_est - e_ref)


def align_world(est: Series, ref: Series, t_min=None):
    """est with the constant world-frame rotation that best maps it onto ref removed.

    An estimator whose world frame is rotated by a constant W (its initial alignment, e.g.
    copied from a biased IMU) reports q_est = W ⊗ q_ref. W is the mean (chordal L2) of
    q_est ⊗ q_ref⁻¹ over the samples — the attitude part of what evo's --align does; the
    result shows the estimator's own error, without its initial-alignment error.
    Returns (aligned Series, W as w x y z, W's angle [deg]).
    """
    sel = np.ones(len(est), bool) if t_min is None else est.t >= t_min
    inside, q_ref = interpolate(ref, est.t[sel])
    if not inside.any():
        return est, rot.IDENTITY.copy(), 0.0
    w = mean_rotation(rot.mul_many(est.q[sel][inside], rot.conj_many(q_ref)))
    aligned = Series(est.t, rot.mul_many(rot.conj(w), est.q))
    return aligned, w, float(np.degrees(rot.angle_between(rot.IDENTITY, w)))


def relative_attitude(est: Series, ref: Series, t_min=None):
    """Relative-attitude error of est against ref (quad_common.relative_attitude.error): both
    taken as motion since est's first sample from t_min inside ref's span, with the fixed
    rotation X = R_ref_est between the two body frames solved from the data, so that the two
    worlds may differ (an estimate in its own world against motion capture).
    Returns (t, quad_common.relative_attitude.RelativeError), or None with fewer than 2
    samples."""
    sel = np.ones(len(est), bool) if t_min is None else est.t >= t_min
    inside, q_ref = interpolate(ref, est.t[sel])
    if inside.sum() < 2:
        return None
    return est.t[sel][inside], rel.error(est.q[sel][inside], q_ref)


def relative_block(result):
    """report.json's relative-attitude figures of relative_attitude()'s result."""
    if result is None:
        return {'rms_deg': float('nan'), 'max_deg': float('nan'), 'n': 0,
                'mount_rpy_deg': [float('nan')] * 3}
    _, r = result
    return {'rms_deg': r.rms_deg, 'max_deg': r.max_deg, 'n': r.n,
            'mount_rpy_deg': [float(v) for v in np.degrees(rot.rotation_to_euler(r.X))]}


def stats(err):
    """mean, std, rms of a 1-D error array (NaN when empty)."""
    err = np.asarray(err, float)
    if err.size == 0:
        return {'mean_deg': float('nan'), 'std_deg': float('nan'), 'rms_deg': float('nan'),
                'max_abs_deg': float('nan'), 'n': 0}
    return {'mean_deg': float(np.mean(err)), 'std_deg': float(np.std(err)),
            'rms_deg': float(np.sqrt(np.mean(err ** 2))),
            'max_abs_deg': float(np.max(np.abs(err))), 'n': int(err.size)}


def axis_stats(errors):
    """{'roll': stats, 'pitch': ..., 'yaw': ...} of an (N, 3) error array."""
    errors = np.asarray(errors, float).reshape(-1, 3)
    return {a: stats(errors[:, i]) for i, a in enumerate(AXES)}


def percentiles(x, which=(50, 90, 99)):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {f'p{p}': float('nan') for p in which} | {'median': float('nan')}
    out = {f'p{p}': float(np.percentile(x, p)) for p in which}
    out['median'] = float(np.median(x))
    out['mean'] = float(np.mean(x))
    return out


def settled_mask(t, t_changes, settle_s, t_start=None):
    """True where t is at least settle_s after the start and after every reference change."""
    t = np.asarray(t, float)
    mask = np.ones(len(t), bool)
    if t_start is not None:
        mask &= t >= t_start + settle_s
    for tc in t_changes:
        mask &= ~((t >= tc) & (t < tc + settle_s))
    return mask


def change_times(t, ref_deg, threshold_deg=0.5):
    """Times at which a reference signal (N, 3) jumps by more than threshold on any axis."""
    ref = np.asarray(ref_deg, float).reshape(-1, 3)
    if len(ref) < 2:
        return []
    jumps = np.any(np.abs(wrap_deg(np.diff(ref, axis=0))) > threshold_deg, axis=1)
    return list(np.asarray(t, float)[1:][jumps])


def step_response(t, y, t_step, y0, y1, window_s):
    """Overshoot [%] and 2 % settling time [s] of y after a step y0 → y1 at t_step."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    sel = (t >= t_step) & (t <= t_step + window_s)
    if sel.sum() < 3 or abs(y1 - y0) < 1e-9:
        return {'overshoot_pct': float('nan'), 'settling_s': float('nan')}
    ts, ys = t[sel] - t_step, (y[sel] - y0) / (y1 - y0)
    overshoot = max(0.0, float(np.max(ys)) - 1.0) * 100.0
    outside = np.nonzero(np.abs(ys - 1.0) > 0.02)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(ys) - 1:
        settling = float('nan')  # never settled within the window
    else:
        settling = float(ts[outside[-1] + 1])
    return {'overshoot_pct': overshoot, 'settling_s': settling}


def tum_lines(t, q, p=None):
    """TUM trajectory format: 'timestamp tx ty tz qx qy qz qw' per line (q: w x y z)."""
    p = np.zeros((len(t), 3)) if p is None else np.asarray(p, float).reshape(-1, 3)
    return [f'{ti:.9f} {a:.6f} {b:.6f} {c:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}'
            for ti, (a, b, c), (x, y, z, w) in zip(t, p, (rot.to_xyzw(qi) for qi in q))]
