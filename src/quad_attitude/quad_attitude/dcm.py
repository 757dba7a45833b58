"""Direction-cosine-matrix (DCM) attitude estimator (thesis §3.2, after Premerlani & Bizard).

Conventions (REP-103): world = ENU ``map``, body = FLU ``base_link``.

``R`` is the rotation of the body in the world, ``v_world = R @ v_body``. Its rows are the
world axes seen from the body, so row 3 (``r_z``) is the world "up" axis in body coordinates:
what a still accelerometer measures, normalised (specific force, +g up when level, so a level
vehicle reads ``accel ~ (0, 0, +9.81)``).

Euler angles are ZYX (``R = Rz(yaw) Ry(pitch) Rx(roll)``): roll about body x (forward), pitch
about body y (left, so positive pitch is nose down), yaw about world z (up). **Yaw = 0 means
the body x axis points along ENU +x (east)**; yaw = +90 deg means it points north (+y).
The magnetometer reference is the horizontal direction of the Earth field in ENU: with
declination ``delta`` (east positive) magnetic north is ``(sin delta, cos delta, 0)``, i.e.
+y for the default ``delta = 0``.

Algorithm, per sample (thesis eq. 3.32-3.49):

1. Drift correction from the *current* estimate and sample (the PI input):
   - roll/pitch error ``e_rp = r_z x g_ref`` with ``g_ref = -a_f / |a_f|`` the measured
     gravity direction (``a_f`` = low-pass-filtered accelerometer); equivalently
     ``a_hat x r_z``. It rotates ``r_z`` toward the measured up direction.
   - yaw error: the magnetometer is tilt-compensated by rotating it into the world with the
     current ``R``; the z component of ``h_meas x h_ref`` (horizontal directions) is the yaw
     error in the world, mapped into the body as ``e_z * r_z``.
   - accelerometer weight ``w = clip(1 - |1 - |a|/g| / band, 0, 1)``: the roll/pitch
     correction backs off when the vehicle accelerates (|a| != g) and is off in free fall.
   - PI: ``omega_P = kp_rp w e_rp + kp_yaw e_yaw``,
     ``omega_I += (ki_rp w e_rp + ki_yaw e_yaw) dt`` (clamped to ``integral_limit``).
     The gyro bias estimate is ``-omega_I``.
2. Kinematics with the corrected rate ``omega = gyro + omega_P + omega_I``:
   ``R <- R [[1, -dz, dy], [dz, 1, -dx], [-dy, dx, 1]]``, ``d = omega dt`` (eq. 3.32).
3. Orthogonalisation, error split between rows X, Y: ``err = X.Y``,
   ``X' = X - err/2 Y``, ``Y' = Y - err/2 X``, ``Z' = X' x Y'``.
4. Renormalisation, Taylor form: ``v <- (3 - v.v)/2 v`` for each row.

The core is written with plain floats: for 3x3 matrices that is several times faster per
sample in CPython than small numpy arrays, and keeps ``update`` free of allocation beyond the
returned state. ``update(state, gyro, accel, mag, dt, params) -> state`` never mutates its input.
"""
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

G0 = 9.80665  # standard gravity [m/s^2]


@dataclass(frozen=True)
class DcmParams:
    """Gains and filters of the DCM estimator (all continuous-time, independent of rate)."""

    # Default gains: grid search of bench/bench_attitude.py on quad_sim rig logs (seeds not
    # used for the comparison); roll/pitch PI poles -0.5 +- 0.5j, yaw PI poles -0.1, -0.2.
    kp_rp: float = 1.0            # roll/pitch proportional gain [rad/s per rad of error]
    ki_rp: float = 0.5            # roll/pitch integral gain [rad/s^2 per rad]
    kp_yaw: float = 0.3           # yaw (magnetometer) proportional gain [rad/s per rad]
    ki_yaw: float = 0.02          # yaw integral gain [rad/s^2 per rad]
    # Accelerometer low-pass time constant [s] (0 = off). For vibration; the filter runs in
    # body axes, so under rotation it lags the gravity direction: on the rig logs of
    # bench_attitude.py 0.01 s costs 3 % and 0.03 s doubles the RMS error, hence off by default.
    accel_lpf_tau: float = 0.0
    accel_weight_band: float = 0.5  # |1 - |a|/g| at which the accel weight reaches 0 [-]
    gravity: float = G0           # local gravity magnitude [m/s^2]
    integral_limit: float = 0.2   # clamp of each component of omega_I (max bias) [rad/s]
    declination: float = 0.0      # magnetic declination, east positive [rad]
    use_mag: bool = True          # apply the magnetometer yaw correction
    # Kinematic update order: False = the first-order matrix of eq. 3.32 (R (I + S(d)));
    # True adds the S(d)^2/2 term of the exponential, cutting the per-step error from
    # O(d^2) to O(d^3) for a handful of extra multiplications.
    second_order: bool = True


class DcmState(NamedTuple):
    """Estimator state (immutable)."""

    r: tuple             # rotation body -> world, row-major 9 floats [-]
    omega_i: tuple       # integral term of the drift PI = -gyro bias estimate [rad/s]
    accel_f: tuple       # low-pass-filtered accelerometer, body [m/s^2]
    omega: tuple         # last drift-corrected angular rate, body [rad/s]
    accel_weight: float  # last accelerometer weight [-]


def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


def initial_state(accel: Sequence[float], mag: Optional[Sequence[float]] = None,
                  params: DcmParams = DcmParams()) -> DcmState:
    """Attitude from one accelerometer (tilt) and magnetometer (heading) sample.

    Without a usable magnetometer sample the heading is set to yaw = 0.
    Raises ValueError if the accelerometer has no direction.
    """
    ax, ay, az = (float(v) for v in accel)
    n = _norm3(ax, ay, az)
    if not math.isfinite(n) or n < 1e-6:
        raise ValueError('accelerometer sample has no usable direction')
    ux, uy, uz = ax / n, ay / n, az / n              # world up in body
    nb = None
    if mag is not None:
        mx, my, mz = (float(v) for v in mag)
        d = mx * ux + my * uy + mz * uz
        hx, hy, hz = mx - d * ux, my - d * uy, mz - d * uz  # horizontal field, body
        hn = _norm3(hx, hy, hz)
        if math.isfinite(hn) and hn > 1e-12:
            nb = (hx / hn, hy / hn, hz / hn)           # magnetic north in body
    if nb is None:
        # yaw = 0: world east is the body x axis projected on the horizontal plane.
        d = ux
        ex, ey, ez = 1.0 - d * ux, -d * uy, -d * uz
        en = _norm3(ex, ey, ez)
        if en < 1e-6:   # body x vertical: use body y instead
            d = uy
            ex, ey, ez = -d * ux, 1.0 - d * uy, -d * uz
            en = _norm3(ex, ey, ez)
        e = (ex / en, ey / en, ez / en)
        nrt = (uy * e[2] - uz * e[1], uz * e[0] - ux * e[2], ux * e[1] - uy * e[0])
        rows = (e, nrt, (ux, uy, uz))
    else:
        # magnetic east = north x up; rows of R_MB are the magnetic-ENU axes in body.
        me = (nb[1] * uz - nb[2] * uy, nb[2] * ux - nb[0] * uz, nb[0] * uy - nb[1] * ux)
        # R_WB = Rz(-declination) R_MB
        c, s = math.cos(params.declination), math.sin(params.declination)
        east = tuple(c * me[i] + s * nb[i] for i in range(3))
        north = tuple(-s * me[i] + c * nb[i] for i in range(3))
        rows = (east, north, (ux, uy, uz))
    r = tuple(v for row in rows for v in row)
    return DcmState(r, (0.0, 0.0, 0.0), (ax, ay, az), (0.0, 0.0, 0.0), 1.0)


def state_from_matrix(r: np.ndarray, omega_i=(0.0, 0.0, 0.0),
                      accel_f=(0.0, 0.0, G0)) -> DcmState:
    """State with a given rotation matrix (3x3, body -> world)."""
    r = np.asarray(r, dtype=float).reshape(9)
    return DcmState(tuple(float(v) for v in r), tuple(float(v) for v in omega_i),
                    tuple(float(v) for v in accel_f), (0.0, 0.0, 0.0), 1.0)


def update(state: DcmState, gyro: Sequence[float], accel: Sequence[float],
           mag: Optional[Sequence[float]], dt: float,
           params: DcmParams = DcmParams()) -> DcmState:
    """One DCM step. gyro [rad/s], accel [m/s^2] (specific force), mag [any unit] in body.

    ``mag = None`` skips the yaw correction for this sample. ``dt`` [s] must be > 0; inputs
    must be finite (see ``sample_problem``).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = state.r
    gx, gy, gz = gyro
    ax, ay, az = accel
    # Accelerometer low-pass filter (first order, exact discretisation).
    fx, fy, fz = state.accel_f
    tau = params.accel_lpf_tau
    if tau > 0.0:
        alpha = 1.0 - math.exp(-dt / tau)
        fx += alpha * (ax - fx)
        fy += alpha * (ay - fy)
        fz += alpha * (az - fz)
    else:
        fx, fy, fz = ax, ay, az

    # Accelerometer weight from the raw magnitude: backs off under acceleration.
    an = _norm3(ax, ay, az)
    w = 1.0 - abs(1.0 - an / params.gravity) / params.accel_weight_band
    w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)

    # Roll/pitch error e_rp = a_hat x r_z (= r_z x g_ref, g_ref = -a_hat), body frame.
    ex = ey = ez = 0.0
    fn = _norm3(fx, fy, fz)
    if w > 0.0 and fn > 1e-6:
        ux, uy, uz = fx / fn, fy / fn, fz / fn
        ex = (uy * r22 - uz * r21) * w
        ey = (uz * r20 - ux * r22) * w
        ez = (ux * r21 - uy * r20) * w
    kp, ki = params.kp_rp, params.ki_rp
    px, py, pz = kp * ex, kp * ey, kp * ez
    ix, iy, iz = ki * ex, ki * ey, ki * ez

    # Yaw error from the tilt-compensated magnetometer.
    if mag is not None and params.use_mag:
        mx, my, mz = mag
        hx = r00 * mx + r01 * my + r02 * mz   # field in world (ENU), horizontal part
        hy = r10 * mx + r11 * my + r12 * mz
        hn = math.sqrt(hx * hx + hy * hy)
        if hn > 0.0:
            dec = params.declination
            cx, cy = math.sin(dec), math.cos(dec)    # magnetic north, ENU
            e_w = (hx * cy - hy * cx) / hn           # z of h_meas x h_ref = sin(error)
            # world z error into body: e_w * r_z
            kpy, kiy = params.kp_yaw * e_w, params.ki_yaw * e_w
            px += kpy * r20
            py += kpy * r21
            pz += kpy * r22
            ix += kiy * r20
            iy += kiy * r21
            iz += kiy * r22

    lim = params.integral_limit
    oix, oiy, oiz = state.omega_i
    oix = min(max(oix + ix * dt, -lim), lim)
    oiy = min(max(oiy + iy * dt, -lim), lim)
    oiz = min(max(oiz + iz * dt, -lim), lim)

    wx, wy, wz = gx + oix, gy + oiy, gz + oiz   # drift-corrected gyro (bias removed)
    dx, dy, dz = (wx + px) * dt, (wy + py) * dt, (wz + pz) * dt

    # Kinematics (eq. 3.32): R <- R [[1,-dz,dy],[dz,1,-dx],[-dy,dx,1]]
    a00 = r00 + r01 * dz - r02 * dy
    a01 = r01 - r00 * dz + r02 * dx
    a02 = r02 + r00 * dy - r01 * dx
    a10 = r10 + r11 * dz - r12 * dy
    a11 = r11 - r10 * dz + r12 * dx
    a12 = r12 + r10 * dy - r11 * dx
    if params.second_order:
        # + R S^2/2 with S^2 = d d^T - |d|^2 I
        h = 0.5 * (dx * dx + dy * dy + dz * dz)
        u0 = 0.5 * (r00 * dx + r01 * dy + r02 * dz)
        u1 = 0.5 * (r10 * dx + r11 * dy + r12 * dz)
        a00 += u0 * dx - h * r00
        a01 += u0 * dy - h * r01
        a02 += u0 * dz - h * r02
        a10 += u1 * dx - h * r10
        a11 += u1 * dy - h * r11
        a12 += u1 * dz - h * r12

    # Orthogonalisation: split the X.Y error between the rows; Z = X x Y.
    err = 0.5 * (a00 * a10 + a01 * a11 + a02 * a12)
    x0, x1, x2 = a00 - err * a10, a01 - err * a11, a02 - err * a12
    y0, y1, y2 = a10 - err * a00, a11 - err * a01, a12 - err * a02
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    # Taylor renormalisation: v <- (3 - v.v)/2 v
    k = 0.5 * (3.0 - (x0 * x0 + x1 * x1 + x2 * x2))
    x0, x1, x2 = k * x0, k * x1, k * x2
    k = 0.5 * (3.0 - (y0 * y0 + y1 * y1 + y2 * y2))
    y0, y1, y2 = k * y0, k * y1, k * y2
    k = 0.5 * (3.0 - (z0 * z0 + z1 * z1 + z2 * z2))
    z0, z1, z2 = k * z0, k * z1, k * z2

    return DcmState((x0, x1, x2, y0, y1, y2, z0, z1, z2), (oix, oiy, oiz),
                    (fx, fy, fz), (wx, wy, wz), w)


# -- input checks -------------------------------------------------------------------------

GYRO_LIMIT = 35.0      # |gyro| above this is not a real sample (2000 deg/s) [rad/s]
ACCEL_LIMIT = 160.0    # |accel| above this is not a real sample (16 g) [m/s^2]
MAG_LIMIT = 1e-3       # |mag| above this is not the Earth field (1 mT) [T]


def sample_problem(gyro, accel, mag=None, gyro_limit=GYRO_LIMIT, accel_limit=ACCEL_LIMIT,
                   mag_limit=MAG_LIMIT) -> Optional[str]:
    """Return a short reason ('non-finite gyro', ...) if the sample is unusable, else None."""
    for name, v, lim in (('gyro', gyro, gyro_limit), ('accel', accel, accel_limit),
                         ('mag', mag, mag_limit)):
        if v is None:
            continue
        if len(v) != 3:
            return f'{name} has {len(v)} components'
        if not all(math.isfinite(c) for c in v):
            return f'non-finite {name}'
        if _norm3(*v) > lim:
            return f'absurd {name} magnitude'
    return None


def sample_before(samples, t, max_age):
    """The newest (stamp, value) of `samples` stamped strictly before `t` and at most
    `max_age` older, else None. Strictly before: a magnetometer sample stamped like the IMU
    sample may still be on its way, and using it only when it happens to be here first would
    make the estimate depend on arrival order (on machine load)."""
    best = None
    for s in samples:
        if t - max_age <= s[0] < t and (best is None or s[0] > best[0]):
            best = s
    return best


# -- helpers ------------------------------------------------------------------------------

def matrix(state: DcmState) -> np.ndarray:
    """Rotation body -> world as a 3x3 array."""
    return np.array(state.r, dtype=float).reshape(3, 3)


def gyro_bias(state: DcmState) -> np.ndarray:
    """Gyro bias estimate [rad/s] (= -integral term)."""
    return -np.array(state.omega_i, dtype=float)


def euler_zyx(r) -> tuple:
    """(roll, pitch, yaw) [rad] of a body -> world rotation (9 floats or 3x3)."""
    r = np.asarray(r, dtype=float).reshape(9)
    roll = math.atan2(r[7], r[8])
    pitch = -math.asin(max(-1.0, min(1.0, r[6])))
    yaw = math.atan2(r[3], r[0])
    return roll, pitch, yaw


def matrix_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), body -> world."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def quat_from_matrix(r) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix."""
    m = np.asarray(r, dtype=float).reshape(3, 3)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def matrix_from_quat(q) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def run(gyro: np.ndarray, accel: np.ndarray, mag: Optional[np.ndarray], dt,
        params: DcmParams = DcmParams(), state: Optional[DcmState] = None):
    """Run the filter over N samples; returns (N x 3 x 3 rotations, N x 3 bias, last state).

    ``dt`` is a scalar or an N array [s]. Initialises from the first sample if ``state`` is None.
    """
    gyro = np.asarray(gyro, dtype=float)
    accel = np.asarray(accel, dtype=float)
    n = len(gyro)
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    g_l, a_l = gyro.tolist(), accel.tolist()
    m_l = np.asarray(mag, dtype=float).tolist() if mag is not None else [None] * n
    if state is None:
        state = initial_state(a_l[0], m_l[0], params)
    rs = np.empty((n, 9))
    bias = np.empty((n, 3))
    for k in range(n):
        state = update(state, g_l[k], a_l[k], m_l[k], float(dts[k]), params)
        rs[k] = state.r
        bias[k] = state.omega_i
    return rs.reshape(n, 3, 3), -bias, state
