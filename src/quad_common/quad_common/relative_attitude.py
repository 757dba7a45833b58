"""Relative-attitude error of an estimate against a truth of another, rigidly attached frame.

An estimator of frame B (e.g. base_link, or the filter's camera) and a truth of frame C (e.g.
the motion-capture camera) are compared as motion since their first sample:
E_k = R_B(0)ᵀ R_B(k) and G_k = R_C(0)ᵀ R_C(k). With the fixed rotation X = R_CB between the
two frames, E_k = Xᵀ G_k X, whatever the worlds of the two are. X is solved from the data:
first from the rotation vectors (E_k and G_k turn about the same axis, seen in B and in C:
a Kabsch fit), then refined by Gauss–Newton on Σ ‖log(E_kᵀ Xᵀ G_k X)‖². The error per
sample is the angle of E_kᵀ Xᵀ G_k X.
"""
from dataclasses import dataclass

import numpy as np

from . import rotations as rot


@dataclass
class RelativeError:
    err_deg: np.ndarray     # per-sample error angle [deg]; NaN where either input is NaN
    X: np.ndarray           # the solved rotation R_CB (3×3)
    rms_deg: float
    max_deg: float
    n: int                  # samples scored


def _log_many(R):
    """Rotation vectors (N, 3) of rotation matrices (N, 3, 3): from the skew-symmetric part
    (exact to rounding near the identity), through the quaternion within 0.01 rad of π."""
    R = np.asarray(R, float).reshape(-1, 3, 3)
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                        R[:, 1, 0] - R[:, 0, 1]], -1)          # sin θ · axis
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)            # cos θ
    s = np.linalg.norm(v, axis=1)
    ang = np.arctan2(s, c)
    out = v * np.where(s > 1e-300, ang / np.maximum(s, 1e-300), 1.0)[:, None]
    for k in np.flatnonzero(ang > np.pi - 0.01):
        out[k] = rot.to_rotvec(rot.from_rotation(R[k]))
    return out


def relative(q):
    """(N, 4) w-first attitudes → rotations since the first (N, 3, 3)."""
    R = rot.to_rotation_many(q)
    return np.einsum('ji,njk->nik', R[0], R)


def solve_mount(E, G, iterations=10):
    """X (3×3) minimising Σ ‖log(E_kᵀ Xᵀ G_k X)‖² over the rotations E, G (N×3×3)."""
    a = _log_many(E)          # axes in B
    b = _log_many(G)          # axes in C: b ≈ X a
    w = np.linalg.norm(b, axis=1)
    if not np.any(w > 1e-3):
        return np.eye(3)      # no motion: the mount cannot be seen
    H = (a * w[:, None]).T @ b
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    X = Vt.T @ D @ U.T
    for _ in range(iterations):
        # residual r_k = log(E_kᵀ Xᵀ G_k X); perturb X ← X exp([δ]) and linearise numerically
        r0 = _log_many(np.einsum('nji,kj,nkl,lm->nim', E, X, G, X))
        J = np.zeros((len(E), 3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = 1e-6
            Xd = X @ rot.to_rotation(rot.from_rotvec(d))
            J[:, :, i] = (_log_many(np.einsum('nji,kj,nkl,lm->nim', E, Xd, G, Xd)) - r0) / 1e-6
        A = J.reshape(-1, 3)
        step = np.linalg.lstsq(A, -r0.ravel(), rcond=None)[0]
        X = X @ rot.to_rotation(rot.from_rotvec(step))
        if np.linalg.norm(step) < 1e-10:
            break
    return X


def error(q_est, q_truth, X=None):
    """RelativeError of attitudes q_est (frame B, N×4 w-first) against q_truth (frame C) at the
    same instants, both taken relative to their first sample. Rows with NaN are skipped (the
    first row must be finite). X: the mount R_CB if known, else solved from these data."""
    q_est = np.asarray(q_est, float)
    q_truth = np.asarray(q_truth, float)
    if q_est.ndim != 2 or q_est.shape[1] != 4 or q_truth.shape != q_est.shape:
        raise ValueError(f'need two N×4 quaternion arrays of one length, got {q_est.shape} '
                         f'and {q_truth.shape}')
    if not len(q_est):
        raise ValueError('no samples')
    ok = np.all(np.isfinite(q_est), axis=1) & np.all(np.isfinite(q_truth), axis=1)
    if not ok[0]:
        raise ValueError('the first sample must hold both an estimate and a truth')
    err = np.full(len(q_est), np.nan)
    E = relative(q_est[ok])
    G = relative(q_truth[ok])
    if X is None:
        X = solve_mount(E, G)
    D = np.einsum('nji,kj,nkl,lm->nim', E, X, G, X)
    ang = np.degrees(np.linalg.norm(_log_many(D), axis=1))
    err[ok] = ang
    return RelativeError(err, X, float(np.sqrt(np.mean(ang ** 2))), float(ang.max()),
                         int(ok.sum()))
