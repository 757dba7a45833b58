"""Rotations in one convention for the whole project (pure numpy).

Quaternions are Hamilton, **w-first** ``[w, x, y, z]`` everywhere inside the code; messages
carry x, y, z, w, and only `to_xyzw` / `from_xyzw` (used by each package's conversions.py)
cross that boundary. ``q_ab`` rotates vectors from frame b into frame a: ``v_a = R(q_ab) v_b``
and ``q_ac = q_ab ⊗ q_bc``. Euler angles are the thesis's Z-Y-X set,
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (REP-103: roll about body x forward, pitch about y left,
yaw about z up).
"""
import math

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def normalize(q):
    """q / |q|; ValueError for a zero or non-finite norm."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f'quaternion {q} has zero or non-finite norm')
    return q / n


def canonical(q):
    """The unit quaternion of q with w ≥ 0 (q and −q are the same rotation)."""
    q = normalize(q)
    return -q if q[0] < 0 else q


def conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)


def left_matrix(q):
    """M_L(q) with q ⊗ p = M_L(q) p (thesis eq. 4.14, ∂(q⊗p)/∂p)."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z],
                     [x, w, -z, y],
                     [y, z, w, -x],
                     [z, -y, x, w]], dtype=float)


def right_matrix(p):
    """M_R(p) with q ⊗ p = M_R(p) q (thesis eq. 4.13, ∂(q⊗p)/∂q)."""
    w, x, y, z = p
    return np.array([[w, -x, -y, -z],
                     [x, w, z, -y],
                     [y, -z, w, x],
                     [z, y, -x, w]], dtype=float)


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
    return canonical(np.array(q))


def from_rotvec(w):
    """q(w): rotation by the angle |w| about w / |w| (thesis: q(ωΔt))."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w)
    if th < 1e-10:
        return normalize(np.array([1.0, 0.5 * w[0], 0.5 * w[1], 0.5 * w[2]]))
    s = np.sin(0.5 * th) / th
    return np.array([np.cos(0.5 * th), s * w[0], s * w[1], s * w[2]])


def to_rotvec(q):
    """Rotation vector (axis · angle, angle ≤ π) of q."""
    q = canonical(q)
    s = np.linalg.norm(q[1:])
    if s < 1e-12:
        return 2.0 * q[1:]
    return 2.0 * np.arctan2(s, q[0]) * q[1:] / s


def skew(v):
    """[v]×: skew(v) @ u = v × u."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def from_euler_rpy(roll, pitch, yaw):
    """q of Z-Y-X Euler angles [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def to_euler_rpy(q):
    """(roll, pitch, yaw) [rad], Z-Y-X, of a unit quaternion."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def euler_to_rotation(roll, pitch, yaw):
    return to_rotation(from_euler_rpy(roll, pitch, yaw))


def rotation_to_euler(R):
    return to_euler_rpy(from_rotation(R))


def angle_between(q1, q2):
    """Rotation angle [rad] of q1⁻¹ ⊗ q2 (from the half-angle's sine and cosine, so it is exact
    also near zero, where an arccos of the dot product cannot resolve below ~1e-8 rad)."""
    c = mul(conj(normalize(q1)), normalize(q2))
    return 2.0 * math.atan2(float(np.linalg.norm(c[1:])), abs(float(c[0])))


def euler_rates_to_body(roll, pitch, droll, dpitch, dyaw):
    """Body angular rate (FLU) [rad/s] from Z-Y-X Euler angles and their rates."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return np.array([droll - sp * dyaw,
                     cr * dpitch + sr * cp * dyaw,
                     -sr * dpitch + cr * cp * dyaw])


def body_to_euler_rates(roll, pitch, wx, wy, wz):
    """Z-Y-X Euler angle rates [rad/s] from the body rate (singular at pitch = ±90°)."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp, tp = math.cos(pitch), math.tan(pitch)
    return np.array([wx + sr * tp * wy + cr * tp * wz,
                     cr * wy - sr * wz,
                     (sr * wy + cr * wz) / cp])


def slerp(q0, q1, s):
    """q0 ⊗ q(s · log(q0⁻¹ ⊗ q1)): the shorter arc from q0 (s = 0) to q1 (s = 1)."""
    return mul(q0, from_rotvec(s * to_rotvec(mul(conj(q0), q1))))


# -- many at once (N × 4 / N × 3 × 3 arrays) --------------------------------------------------
def to_rotation_many(q):
    """(N, 4) quaternions → (N, 3, 3) rotation matrices (normalised first)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def from_rotation_many(R):
    """(N, 3, 3) rotation matrices → (N, 4) unit quaternions, w ≥ 0."""
    R = np.asarray(R, dtype=float)
    q = np.empty((len(R), 4))
    q[:, 0] = np.sqrt(np.maximum(0.0, 1.0 + R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2])) / 2
    q[:, 1] = np.sqrt(np.maximum(0.0, 1.0 + R[:, 0, 0] - R[:, 1, 1] - R[:, 2, 2])) / 2
    q[:, 2] = np.sqrt(np.maximum(0.0, 1.0 - R[:, 0, 0] + R[:, 1, 1] - R[:, 2, 2])) / 2
    q[:, 3] = np.sqrt(np.maximum(0.0, 1.0 - R[:, 0, 0] - R[:, 1, 1] + R[:, 2, 2])) / 2
    q[:, 1] = np.copysign(q[:, 1], R[:, 2, 1] - R[:, 1, 2])
    q[:, 2] = np.copysign(q[:, 2], R[:, 0, 2] - R[:, 2, 0])
    q[:, 3] = np.copysign(q[:, 3], R[:, 1, 0] - R[:, 0, 1])
    return q / np.linalg.norm(q, axis=1)[:, None]


def mul_many(q, p):
    """Hamilton products q ⊗ p of (N, 4) arrays (either may be one quaternion, broadcast)."""
    q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(p, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def conj_many(q):
    """(N, 4) conjugates."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def to_euler_rpy_many(q):
    """(N, 4) unit quaternions → (N, 3) roll, pitch, yaw [rad], Z-Y-X (to_euler_rpy's
    formulae)."""
    w, x, y, z = np.asarray(q, dtype=float).reshape(-1, 4).T
    return np.stack([np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                     np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)),
                     np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))], -1)


def from_euler_rpy_many(e):
    """(N, 3) roll, pitch, yaw [rad] → (N, 4) quaternions (from_euler_rpy's formulae)."""
    h = 0.5 * np.asarray(e, dtype=float).reshape(-1, 3)
    cr, cp, cy = np.cos(h).T
    sr, sp, sy = np.sin(h).T
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], -1)


def slerp_many(tq, q, t):
    """Quaternions q (N, 4) at times tq, interpolated (slerp, shorter arc) at times t
    (clamped to [tq[0], tq[-1]])."""
    q = np.asarray(q, dtype=float)
    t = np.clip(t, tq[0], tq[-1])
    i = np.clip(np.searchsorted(tq, t, side='right') - 1, 0, len(tq) - 2)
    u = ((t - tq[i]) / np.maximum(tq[i + 1] - tq[i], 1e-12))[:, None]
    a, b = q[i], q[i + 1].copy()
    d = np.sum(a * b, axis=1)
    b[d < 0] *= -1
    d = np.abs(d)[:, None]
    th = np.arccos(np.clip(d, -1.0, 1.0))
    sn = np.sin(th)
    small = sn[:, 0] < 1e-6
    wa = np.where(small[:, None], 1 - u, np.sin((1 - u) * th) / np.where(small[:, None], 1, sn))
    wb = np.where(small[:, None], u, np.sin(u * th) / np.where(small[:, None], 1, sn))
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=1)[:, None]


# -- the message boundary (x, y, z, w) ------------------------------------------------------
def to_xyzw(q_wxyz):
    """x, y, z, w of a w-first quaternion (what geometry_msgs/Quaternion carries)."""
    w, x, y, z = q_wxyz
    return np.array([x, y, z, w], dtype=float)


def from_xyzw(q_xyzw):
    """w-first quaternion of x, y, z, w."""
    x, y, z, w = q_xyzw
    return np.array([w, x, y, z], dtype=float)


def many_to_xyzw(q_wxyz):
    """(N, 4) w-first → x, y, z, w (file formats such as TUM carry x, y, z, w)."""
    return np.asarray(q_wxyz, dtype=float)[:, [1, 2, 3, 0]]


def many_from_xyzw(q_xyzw):
    """(N, 4) x, y, z, w → w-first."""
    return np.asarray(q_xyzw, dtype=float)[:, [3, 0, 1, 2]]
