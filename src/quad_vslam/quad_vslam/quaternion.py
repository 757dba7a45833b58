"""The filter's quaternion Jacobians (thesis eq. 4.13–4.16); the rotations themselves are
quad_common.rotations (Hamilton, w-first ``[w, x, y, z]``), re-exported here for the filter code.

``q_ab`` rotates vectors from frame b into frame a: ``v_a = R(q_ab) v_b``; ``q_ac = q_ab ⊗ q_bc``.
"""
import numpy as np
from quad_common.rotations import (angle_between, conj, from_euler_rpy,  # noqa: F401
                                   from_rotation, from_rotvec, IDENTITY, left_matrix, mul,
                                   normalize, right_matrix, skew, to_euler_rpy, to_rotation,
                                   to_rotvec)


_EYE3 = np.eye(3)


def from_omega_dt_jacobian(omega, dt):
    """∂q(ωΔt)/∂ω (4×3), thesis eq. 4.15–4.16."""
    omega = np.asarray(omega, dtype=float)
    th = np.linalg.norm(omega)
    a = 0.5 * dt
    J = np.zeros((4, 3))
    if th < 1e-10:
        # limit of the expressions below for |ω| → 0
        J[0] = -a * a * omega
        J[1:] = a * np.eye(3)
        return J
    s, c = np.sin(a * th), np.cos(a * th)
    u = omega / th
    uu = np.outer(u, u)
    J[0] = -a * s * u
    J[1:] = (s / th) * (_EYE3 - uu) + a * c * uu
    return J


def rotate_jacobian(q, v):
    """∂(R(q) v)/∂q (3×4) for a unit quaternion q = [w, u]."""
    w = q[0]
    u = np.asarray(q[1:])
    v = np.asarray(v, dtype=float)
    dw = 2.0 * (w * v + np.cross(u, v))
    du = (-2.0 * np.outer(v, u) + 2.0 * np.outer(u, v) + 2.0 * np.dot(u, v) * np.eye(3)
          - 2.0 * w * skew(v))
    return np.column_stack([dw, du])


def rotate_jacobian_many(q, V):
    """∂(R(q) v_k)/∂q for the rows v_k of V (N×3) → (N, 3, 4)."""
    w = q[0]
    u = np.asarray(q[1:])
    V = np.asarray(V, dtype=float)
    n = V.shape[0]
    J = np.empty((n, 3, 4))
    J[:, :, 0] = 2.0 * (w * V + np.cross(u, V))
    uv = V @ u
    J[:, :, 1:] = (-2.0 * V[:, :, None] * u[None, None, :]
                   + 2.0 * u[None, :, None] * V[:, None, :]
                   + 2.0 * uv[:, None, None] * np.eye(3)[None])
    # -2 w [v]×
    J[:, 0, 2] += 2.0 * w * V[:, 2]
    J[:, 0, 3] -= 2.0 * w * V[:, 1]
    J[:, 1, 1] -= 2.0 * w * V[:, 2]
    J[:, 1, 3] += 2.0 * w * V[:, 0]
    J[:, 2, 1] += 2.0 * w * V[:, 1]
    J[:, 2, 2] -= 2.0 * w * V[:, 0]
    return J


CONJ_JACOBIAN = np.diag([1.0, -1.0, -1.0, -1.0])


def normalize_jacobian(q):
    """∂(q/|q|)/∂q (4×4)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    return (np.eye(4) - np.outer(q, q) / (n * n)) / n
