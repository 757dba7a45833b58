"""Hamilton quaternions, w-first ``[w, x, y, z]`` inside the core (messages use x, y, z, w).

``q_ab`` rotates vectors from frame b into frame a: ``v_a = R(q_ab) v_b``; ``q_ac = q_ab ⊗ q_bc``.
Jacobians of the product and of ``q(ωΔt)`` follow thesis eq. 4.13–4.16.
"""
import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def normalize(q):
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError('quaternion has zero or non-finite norm')
    return q / n


def conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def left_matrix(q):
    """M_L(q) with q ⊗ p = M_L(q) p (thesis eq. 4.14, ∂(q⊗p)/∂p)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z],
                     [x, w, -z, y],
                     [y, z, w, -x],
                     [z, -y, x, w]])


def right_matrix(p):
    """M_R(p) with q ⊗ p = M_R(p) q (thesis eq. 4.13, ∂(q⊗p)/∂q)."""
    w, x, y, z = p
    return np.array([[w, -x, -y, -z],
                     [x, w, z, -y],
                     [y, -z, w, x],
                     [z, y, -x, w]])


def mul(q, p):
    """Hamilton product q ⊗ p."""
    return left_matrix(q) @ np.asarray(p, dtype=float)


def to_rotation(q):
    """Rotation matrix R(q) of a unit quaternion."""
    w, x, y, z = q
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


def from_rotation(R):
    """Unit quaternion (w ≥ 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
             (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s,
             (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s,
             (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s,
             0.25 * s]
    q = np.array(q)
    return normalize(q if q[0] >= 0 else -q)


def from_rotvec(w):
    """q(w): rotation by the angle |w| about w / |w| (thesis: q(ωΔt))."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w)
    if th < 1e-10:
        return normalize(np.array([1.0, 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]]))
    s = np.sin(0.5 * th) / th
    return np.array([np.cos(0.5 * th), s * w[0], s * w[1], s * w[2]])


def to_rotvec(q):
    q = normalize(q)
    if q[0] < 0:
        q = -q
    s = np.linalg.norm(q[1:])
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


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
    J[0] = -a * s * u
    J[1:] = (s / th) * (np.eye(3) - np.outer(u, u)) + a * c * np.outer(u, u)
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


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def to_euler_rpy(q):
    """Roll, pitch, yaw [rad] (intrinsic z-y'-x'' / REP-103 fixed-axis x-y-z) of q_world_body."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def from_euler_rpy(roll, pitch, yaw):
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def angle_between(q1, q2):
    """Rotation angle [rad] of q1⁻¹ ⊗ q2."""
    d = abs(float(np.dot(normalize(q1), normalize(q2))))
    return 2.0 * np.arccos(min(1.0, d))
