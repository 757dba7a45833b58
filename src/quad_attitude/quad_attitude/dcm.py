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
``update`` runs fast forms of the per-sample code (see its docstring); ``_update_robust`` and
``_update_thesis`` are the readable reference implementations they are tested against.
"""
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np
from quad_common import rotations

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
    # -- estimator mode ----------------------------------------------------------------
    # 'robust' (default): the thesis DCM (same kinematics, renormalisation and PI drift
    # correction) with three additions, each switched off in 'thesis' mode:
    #   1. bias start-up: during the first `startup_time` s the gyro is averaged while the
    #      vehicle is still (the mean is the bias, used as the initial omega_I) and the
    #      attitude is pulled to the accelerometer with `kp_startup`;
    #   2. adaptive accelerometer trust: w = 1 / (1 + v / accel_noise^2 + c / accel_error_ref^2)
    #      with v the low-passed (|a|/g - 1)^2 (vibration, thrust changes) and c the
    #      low-passed |e_rp|^2 (disagreement of the accelerometer with the gyro-propagated
    #      attitude: manoeuvres, thrust-only accelerometer in flight); both over `trust_tau`.
    #      kp_eff = kp_min + (kp_rp - kp_min) w: in flight the accelerometer is a slow
    #      reference, at rest or on a stand a fast one;
    #   3. rate gating of the bias integral: ki_eff = ki_rp w (w + (1 - w)(1 - |omega| /
    #      ki_rate_band)+), so with a distrusted accelerometer the bias is learned when the
    #      vehicle is not rotating;
    #   4. accelerometer misalignment estimate delta (a small body-fixed rotation, |delta_i|
    #      <= align_limit): the measured direction is corrected to u + delta x u and delta
    #      adapts with -k_align w (omega x e_rp) / (1 + J / align_info_half), observable once
    #      the vehicle rotates; J = integral of w |omega|^2 dt, the trusted excitation seen so
    #      far: a constant is learned fast at first, then averaged ever more finely. Each
    #      axis is applied in proportion to its significance, delta_i^2 / (delta_i^2 +
    #      align_significance V_i), V_i the sum of the squared increments of delta_i (the
    #      variance the estimate would have if they were noise alone): an aligned sensor's
    #      estimate, a random walk, is not applied, a real misalignment (the increments add
    #      up coherently, delta_i^2 >> V_i) is;
    #   5. each measurement is compared with the attitude at its own time: e_rp and the
    #      magnetometer error use R (I + S(omega dt)), the gyro-propagated attitude at the
    #      sample's stamp (the thesis compares it with the attitude one sample earlier, an
    #      error of omega dt that the P gain then follows);
    #   6. magnetometer trust: the field's magnitude and its angle to the vertical are the
    #      Earth's, constant where the vehicle flies; their means over the start-up phase are
    #      the reference, and the yaw correction is weighted by 1 / (1 + d / mag_error_ref^2),
    #      d = the squared deviations of |m| / |m_ref| - 1 and of the vertical component of
    #      the unit field, each low-passed over MAG_TAU (the sensor noise averaged, a
    #      disturbance kept): a disturbance (motor currents, iron nearby) is not followed, the
    #      yaw holds on the gyro meanwhile. A field that stays different (trust below 1/2)
    #      for MAG_RECOVER_S is the field: the reference is learned again (a start-up next to
    #      iron, a new site).
    # 'thesis': eq. 3.32-3.49 as before (fixed PI gains, per-sample magnitude weight).
    mode: str = 'robust'
    startup_time: float = 3.0      # start-up phase length [s] (0 = none)
    kp_startup: float = 2.0        # roll/pitch P gain in the start-up phase [rad/s per rad]
    still_rate: float = 0.03       # low-passed gyro deviation that ends 'still' [rad/s]
    kp_min: float = 0.2            # roll/pitch P gain floor at zero accelerometer trust [rad/s]
    accel_noise: float = 0.02      # |a|/g - 1 RMS at which the vibration halves the trust [-]
    accel_error_ref: float = 0.015  # RMS roll/pitch disagreement that halves the trust [rad]
    trust_tau: float = 1.0         # time constant of the trust statistics [s]
    ki_rate_band: float = 0.3      # |omega| at which the bias integral stops [rad/s]
    k_align: float = 12.0          # accelerometer misalignment adaptation gain [1/rad]
    align_info_half: float = 0.2   # excitation J at which that gain has halved, 0 = constant
    #                                gain [rad^2/s]
    align_limit: float = 0.05      # max accelerometer misalignment estimate per axis [rad]
    align_significance: float = 9.0  # delta_i^2 / V_i at which half of it is applied, 0 =
    #                                  all of it [-]
    mag_error_ref: float = 0.01    # field deviation from the reference (low-passed) that
    #                                halves the magnetometer trust [-]

    def __post_init__(self):
        # constants of update's fast paths, derived once (attributes, not dataclass fields)
        object.__setattr__(self, '_fast', _fast_constants(self))
        object.__setattr__(self, '_thesis', _thesis_constants(self))


def _fast_constants(p):
    """The constants ``update`` unpacks per sample in robust mode, or None (thesis mode, or
    parameters the fast path cannot take, e.g. a zero divisor: the reference runs then)."""
    if p.mode == 'thesis':
        return None
    try:
        an, ae, dec = p.accel_noise, p.accel_error_ref, p.declination
        return (1.0 / p.gravity, 1.0 / p.accel_weight_band, float(p.trust_tau),
                1.0 / p.trust_tau, float(p.startup_time), 1.0 / (an * an), 1.0 / (ae * ae),
                float(p.kp_min), p.kp_rp - p.kp_min, float(p.ki_rp), float(p.ki_yaw),
                1.0 / p.ki_rate_band, -p.k_align, float(p.align_limit), -p.align_limit,
                bool(p.use_mag), float(p.kp_yaw), math.cos(dec), math.sin(dec),
                float(p.integral_limit), -p.integral_limit, bool(p.second_order),
                1.0 / p.align_info_half if p.align_info_half > 0.0 else 0.0,
                float(p.align_significance), 1.0 / (p.mag_error_ref * p.mag_error_ref))
    except (ArithmeticError, TypeError, ValueError):
        return None


def _thesis_constants(p):
    """The constants of ``_thesis_fast`` (thesis mode), or None (then ``_update_thesis``)."""
    if p.mode != 'thesis':
        return None
    try:
        return (p.accel_lpf_tau, p.gravity, p.accel_weight_band, p.kp_rp, p.ki_rp,
                bool(p.use_mag), p.kp_yaw, p.ki_yaw, math.sin(p.declination),
                math.cos(p.declination), p.integral_limit, -p.integral_limit,
                bool(p.second_order))
    except (ArithmeticError, TypeError, ValueError):
        return None


MODES = ('robust', 'thesis')
STILL_TAU = 0.1         # gyro low-pass time constant of the stillness test [s]
STILL_MIN = 40          # samples needed for a start-up bias estimate [-]
STILL_BLOCK = 0.25      # block length of the start-up average [s]
MAG_REF_MIN = 40        # magnetometer samples of the field reference (and the start-up) [-]
MAG_TAU = 0.1           # low-pass time constant of the field deviations [s]
INV_MAG_TAU = 1.0 / MAG_TAU
MAG_RECOVER_S = 30.0    # trust below 1/2 this long: the field reference is learned again [s]


class DcmState(NamedTuple):
    """Estimator state (immutable)."""

    r: tuple             # rotation body -> world, row-major 9 floats [-]
    omega_i: tuple       # integral term of the drift PI = -gyro bias estimate [rad/s]
    accel_f: tuple       # low-pass-filtered accelerometer, body [m/s^2]
    omega: tuple         # last drift-corrected angular rate, body [rad/s]
    accel_weight: float  # last accelerometer weight [-] (robust mode: the trust w)
    # robust mode only (defaults: start of the start-up phase)
    t: float = 0.0               # time since the start [s]
    vib: float = 0.0             # low-passed (|a|/g - 1)^2 [-]
    err: float = 0.0             # low-passed |e_rp|^2 [rad^2]
    gyro_lp: tuple = None        # low-passed gyro of the stillness test [rad/s]
    still_sum: tuple = (0.0,) * 13  # gyro sums while still (see _update_robust) [rad/s]
    still_n: int = 0             # 0 while averaging the start-up bias, -1 once closed
    align: tuple = (0.0, 0.0, 0.0)  # accelerometer misalignment estimate (small rotation) [rad]
    err_mean: tuple = (0.0, 0.0, 0.0)  # low-passed e_rp [rad]
    align_j: float = 0.0         # excitation J of the misalignment gain (DcmParams) [rad^2/s]
    align_var: tuple = (0.0, 0.0, 0.0)  # sum of the squared increments of align [rad^2]
    mag_ref: tuple = (0.0, 0.0, 0.0)    # start-up field: samples, sum |m|, sum of up . m / |m|
    mag_dev: tuple = (0.0, 0.0)  # low-passed |m| / |m_ref| - 1, up . m / |m| deviation [-]
    mag_t: float = 0.0           # time of the last magnetometer sample (t) [s]
    mag_low: float = 0.0         # time the magnetometer trust has been below 1/2 [s]


def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


def _significant(d, v, sig):
    """An estimate d with noise variance bound v, applied in proportion to its significance:
    d * d^2 / (d^2 + sig v) (robust addition 4)."""
    d2 = d * d
    den = d2 + sig * v
    return d * d2 / den if den > 0.0 else 0.0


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


_new = tuple.__new__   # DcmState without NamedTuple's Python-level __new__
_THESIS_TAIL = tuple(DcmState._field_defaults[f] for f in DcmState._fields[5:])
_sqrt = math.sqrt


def update(state: DcmState, gyro: Sequence[float], accel: Sequence[float],
           mag: Optional[Sequence[float]], dt: float,
           params: DcmParams = DcmParams()) -> DcmState:
    """One DCM step. gyro [rad/s], accel [m/s^2] (specific force), mag [any unit] in body.

    ``mag = None`` skips the yaw correction for this sample. ``dt`` [s] must be > 0; inputs
    must be finite (see ``sample_problem``). ``params.mode`` selects the robust (default) or
    the thesis (eq. 3.32-3.49) drift correction; both share the kinematics.

    Implementation: the robust mode runs below, a fast form of ``_update_robust`` (the
    readable reference, same equations): the constants derived once per DcmParams, the
    state unpacked in one statement and built without NamedTuple's Python-level ``__new__``,
    reciprocals instead of divisions, no stores in clamps that do not bite, the start-up
    bookkeeping out of line, the second-order kinematics as ``R M`` with
    ``M = I + S + S^2/2`` built once. It differs from the reference by rounding only
    (test_dcm_fast.py: <= 1e-12 on the real EuRoC flight, simulated logs, up to 44 rad/s).
    The thesis mode runs ``_thesis_fast``, ``_update_thesis`` with the same floating-point
    operations in the same order (bit-identical, also checked there).
    """
    try:
        k = params._fast
    except AttributeError:      # not a DcmParams: the readable implementations
        if params.mode == 'thesis':
            return _update_thesis(state, gyro, accel, mag, dt, params)
        return _update_robust(state, gyro, accel, mag, dt, params)
    if k is None:
        k = params._thesis
        if k is not None:
            return _thesis_fast(state, gyro, accel, mag, dt, k)
        if params.mode == 'thesis':
            return _update_thesis(state, gyro, accel, mag, dt, params)
        return _update_robust(state, gyro, accel, mag, dt, params)
    (inv_g, inv_band, tau, inv_tau, t_start, c_vib, c_err, kp_min, dkp, ki_rp, ki_yaw,
     inv_rate, nk_align, la, nla, use_mag, kp_yaw, cdec, sdec, lim, nlim, second, inv_half,
     sig, c_mag) = k
    ((r00, r01, r02, r10, r11, r12, r20, r21, r22), (oix, oiy, oiz), _, _, _, t, vib, err, glp,
     still_sum, still_n, (dlx, dly, dlz), (mx_, my_, mz_), aj, (vax, vay, vaz), mref, mdev,
     mt, mlow) = state
    gx, gy, gz = gyro
    ax, ay, az = accel
    t += dt
    an = _sqrt(ax * ax + ay * ay + az * az)
    dev = an * inv_g - 1.0
    # thesis magnitude weight clip(1 - |dev| / band, 0, 1) (1 - |dev| / band <= 1 always)
    if dev < 0.0:
        wm = 1.0 + dev * inv_band
    else:
        wm = 1.0 - dev * inv_band
    if wm < 0.0:
        wm = 0.0
    # r_z at this sample's time: the row of R (I + S(q)), q = (gyro - bias) dt: r + r x q
    qx, qy, qz = (gx + oix) * dt, (gy + oiy) * dt, (gz + oiz) * dt
    c20, c21, c22 = r20 + r21 * qz - r22 * qy, r21 + r22 * qx - r20 * qz, r22 + r20 * qy - r21 * qx
    # e_rp = (u + d x u) x r_z, u = a / |a|, d the significant part of delta
    if an > 1e-6:
        ia = 1.0 / an
        if sig != 0.0:
            bx, by, bz = _significant(dlx, vax, sig), _significant(dly, vay, sig), \
                _significant(dlz, vaz, sig)
        else:
            bx, by, bz = dlx, dly, dlz
        vx = (ax + by * az - bz * ay) * ia
        vy = (ay + bz * ax - bx * az) * ia
        vz = (az + bx * ay - by * ax) * ia
        ex = vy * c22 - vz * c21
        ey = vz * c20 - vx * c22
        ez = vx * c21 - vy * c20
    else:
        ex = ey = ez = 0.0
    # trust statistics
    al = dt * inv_tau if dt < tau else 1.0
    vib += al * (dev * dev - vib)
    mx_ += al * (ex - mx_)
    my_ += al * (ey - my_)
    mz_ += al * (ez - mz_)
    ux, uy, uz = ex - mx_, ey - my_, ez - mz_
    err += al * (ux * ux + uy * uy + uz * uz - err)
    if t > t_start:
        w = wm / (1.0 + vib * c_vib + err * c_err)
        kp_e = kp_min * wm + dkp * w
        wx, wy, wz = gx + oix, gy + oiy, gz + oiz
        wr = 1.0 - _sqrt(wx * wx + wy * wy + wz * wz) * inv_rate
        if wr < 0.0:
            wr = 0.0
        wr = w + (1.0 - w) * wr
        kiy = ki_yaw * wr
        if nk_align != 0.0:
            aj += w * (wx * wx + wy * wy + wz * wz) * dt
            ka = nk_align * w * dt / (1.0 + aj * inv_half)
            cx, cy = ka * (wy * ez - wz * ey), ka * (wz * ex - wx * ez)
            cz = ka * (wx * ey - wy * ex)
            dlx += cx
            dly += cy
            dlz += cz
            vax += cx * cx
            vay += cy * cy
            vaz += cz * cz
            if dlx > la:
                dlx = la
            elif dlx < nla:
                dlx = nla
            if dly > la:
                dly = la
            elif dly < nla:
                dly = nla
            if dlz > la:
                dlz = la
            elif dlz < nla:
                dlz = nla
        if still_n == 0:     # start-up over with the average still open: it is the bias
            oix, oiy, oiz = _startup_bias(still_sum, oix, oiy, oiz, lim)
            still_n = -1
        ki_e = ki_rp * w * wr * dt
        oix += ki_e * ex
        oiy += ki_e * ey
        oiz += ki_e * ez
    else:
        # start-up (see _update_robust): fast P gain, no integral, the still gyro averaged
        kp_e, w, kiy = params.kp_startup * wm, wm, 0.0
        if still_n == 0:
            st = _startup_average(glp, still_sum, gx, gy, gz, dev, dt, t, params.still_rate)
            glp, still_sum = st[0], st[1]
            if st[2]:     # motion: the average is closed, it is the bias
                oix, oiy, oiz = _startup_bias(still_sum, oix, oiy, oiz, lim)
                still_n = -1
    px, py, pz = kp_e * ex, kp_e * ey, kp_e * ez
    if use_mag and mag is not None:
        mx, my, mz = mag
        # the field in world x, y by the rows of R (I + S(q)), as r_z above
        hx = (r00 + r01 * qz - r02 * qy) * mx + (r01 + r02 * qx - r00 * qz) * my + \
            (r02 + r00 * qy - r01 * qx) * mz
        hy = (r10 + r11 * qz - r12 * qy) * mx + (r11 + r12 * qx - r10 * qz) * my + \
            (r12 + r10 * qy - r11 * qx) * mz
        hn = _sqrt(hx * hx + hy * hy)
        if hn > 0.0:
            e_w = (hx * cdec - hy * sdec) / hn
            # the field's agreement with the start-up reference (see _update_robust)
            mn = _sqrt(mx * mx + my * my + mz * mz)
            up = (c20 * mx + c21 * my + c22 * mz) / mn
            n_ref = mref[0]
            if n_ref >= MAG_REF_MIN and t > t_start:
                am = (t - mt) * INV_MAG_TAU
                if am > 1.0:
                    am = 1.0
                dn = mdev[0] + am * (mn * n_ref / mref[1] - 1.0 - mdev[0])
                du = mdev[1] + am * (up - mref[2] / n_ref - mdev[1])
                mdev = (dn, du)
                wd = 1.0 + (dn * dn + du * du) * c_mag
                e_w /= wd
                mlow = mlow + (t - mt) if wd > 2.0 else 0.0
                if mlow > MAG_RECOVER_S:
                    mref, mdev, mlow = (0.0, 0.0, 0.0), (0.0, 0.0), 0.0
            else:
                mref = (n_ref + 1, mref[1] + mn, mref[2] + up)
            mt = t
            kpy, kiy = kp_yaw * e_w, kiy * e_w * dt
            px += kpy * c20
            py += kpy * c21
            pz += kpy * c22
            oix += kiy * c20
            oiy += kiy * c21
            oiz += kiy * c22
    if oix > lim:
        oix = lim
    elif oix < nlim:
        oix = nlim
    if oiy > lim:
        oiy = lim
    elif oiy < nlim:
        oiy = nlim
    if oiz > lim:
        oiz = lim
    elif oiz < nlim:
        oiz = nlim
    wx, wy, wz = gx + oix, gy + oiy, gz + oiz
    dx, dy, dz = (wx + px) * dt, (wy + py) * dt, (wz + pz) * dt
    if not second:      # first-order kinematics (eq. 3.32): the reference _propagate
        return _new(DcmState, (_propagate(r00, r01, r02, r10, r11, r12, r20, r21, r22, dx, dy,
                                          dz, False), (oix, oiy, oiz), (ax, ay, az),
                               (wx, wy, wz), w, t, vib, err, glp, still_sum, still_n,
                               (dlx, dly, dlz), (mx_, my_, mz_), aj, (vax, vay, vaz),
                               mref, mdev, mt, mlow))
    # Kinematics: R <- R M, M = I + S(d) + S(d)^2/2 (S^2 = d d^T - |d|^2 I); rows X, Y only.
    hx, hy = 0.5 * dx, 0.5 * dy
    pxx, pyy, pzz = hx * dx, hy * dy, 0.5 * dz * dz
    pxy, pxz, pyz = hx * dy, hx * dz, hy * dz
    m00, m11, m22 = 1.0 - pyy - pzz, 1.0 - pxx - pzz, 1.0 - pxx - pyy
    m01, m10, m02, m20, m12, m21 = pxy - dz, pxy + dz, pxz + dy, pxz - dy, pyz - dx, pyz + dx
    a00 = r00 * m00 + r01 * m10 + r02 * m20
    a01 = r00 * m01 + r01 * m11 + r02 * m21
    a02 = r00 * m02 + r01 * m12 + r02 * m22
    a10 = r10 * m00 + r11 * m10 + r12 * m20
    a11 = r10 * m01 + r11 * m11 + r12 * m21
    a12 = r10 * m02 + r11 * m12 + r12 * m22
    # Orthogonalisation (X.Y error split), Z = X x Y, Taylor renormalisation (as _propagate).
    e = 0.5 * (a00 * a10 + a01 * a11 + a02 * a12)
    x0, x1, x2 = a00 - e * a10, a01 - e * a11, a02 - e * a12
    y0, y1, y2 = a10 - e * a00, a11 - e * a01, a12 - e * a02
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    e = 1.5 - 0.5 * (x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = e * x0, e * x1, e * x2
    e = 1.5 - 0.5 * (y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = e * y0, e * y1, e * y2
    e = 1.5 - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2)
    return _new(DcmState, ((x0, x1, x2, y0, y1, y2, e * z0, e * z1, e * z2), (oix, oiy, oiz),
                           (ax, ay, az), (wx, wy, wz), w, t, vib, err, glp, still_sum, still_n,
                           (dlx, dly, dlz), (mx_, my_, mz_), aj, (vax, vay, vaz), mref,
                           mdev, mt, mlow))


def _thesis_fast(state, gyro, accel, mag, dt, k):
    """``_update_thesis`` with ``_propagate`` inlined and the parameters unpacked once: the
    same floating-point operations in the same order, so bit-identical (test_dcm_fast.py)."""
    (tau, gravity, band, kp, ki, use_mag, kp_yaw, ki_yaw, cx, cy, lim, nlim, second) = k
    (r00, r01, r02, r10, r11, r12, r20, r21, r22), (oix, oiy, oiz), (fx, fy, fz) = state[:3]
    gx, gy, gz = gyro
    ax, ay, az = accel
    if tau > 0.0:
        alpha = 1.0 - math.exp(-dt / tau)
        fx += alpha * (ax - fx)
        fy += alpha * (ay - fy)
        fz += alpha * (az - fz)
    else:
        fx, fy, fz = ax, ay, az
    w = 1.0 - _sqrt(ax * ax + ay * ay + az * az) / gravity
    w = 1.0 - (-w if w < 0.0 else w) / band
    if w < 0.0:
        w = 0.0
    elif w > 1.0:
        w = 1.0
    fn = _sqrt(fx * fx + fy * fy + fz * fz)
    if w > 0.0 and fn > 1e-6:
        ux, uy, uz = fx / fn, fy / fn, fz / fn
        ex = (uy * r22 - uz * r21) * w
        ey = (uz * r20 - ux * r22) * w
        ez = (ux * r21 - uy * r20) * w
    else:
        ex = ey = ez = 0.0
    px, py, pz = kp * ex, kp * ey, kp * ez
    ix, iy, iz = ki * ex, ki * ey, ki * ez
    if mag is not None and use_mag:
        mx, my, mz = mag
        hx = r00 * mx + r01 * my + r02 * mz
        hy = r10 * mx + r11 * my + r12 * mz
        hn = _sqrt(hx * hx + hy * hy)
        if hn > 0.0:
            e_w = (hx * cy - hy * cx) / hn
            kpy, kiy = kp_yaw * e_w, ki_yaw * e_w
            px += kpy * r20
            py += kpy * r21
            pz += kpy * r22
            ix += kiy * r20
            iy += kiy * r21
            iz += kiy * r22
    oix = min(max(oix + ix * dt, nlim), lim)
    oiy = min(max(oiy + iy * dt, nlim), lim)
    oiz = min(max(oiz + iz * dt, nlim), lim)
    wx, wy, wz = gx + oix, gy + oiy, gz + oiz
    dx, dy, dz = (wx + px) * dt, (wy + py) * dt, (wz + pz) * dt
    # _propagate, inlined
    a00 = r00 + r01 * dz - r02 * dy
    a01 = r01 - r00 * dz + r02 * dx
    a02 = r02 + r00 * dy - r01 * dx
    a10 = r10 + r11 * dz - r12 * dy
    a11 = r11 - r10 * dz + r12 * dx
    a12 = r12 + r10 * dy - r11 * dx
    if second:
        h = 0.5 * (dx * dx + dy * dy + dz * dz)
        u0 = 0.5 * (r00 * dx + r01 * dy + r02 * dz)
        u1 = 0.5 * (r10 * dx + r11 * dy + r12 * dz)
        a00 += u0 * dx - h * r00
        a01 += u0 * dy - h * r01
        a02 += u0 * dz - h * r02
        a10 += u1 * dx - h * r10
        a11 += u1 * dy - h * r11
        a12 += u1 * dz - h * r12
    e = 0.5 * (a00 * a10 + a01 * a11 + a02 * a12)
    x0, x1, x2 = a00 - e * a10, a01 - e * a11, a02 - e * a12
    y0, y1, y2 = a10 - e * a00, a11 - e * a01, a12 - e * a02
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    e = 0.5 * (3.0 - (x0 * x0 + x1 * x1 + x2 * x2))
    x0, x1, x2 = e * x0, e * x1, e * x2
    e = 0.5 * (3.0 - (y0 * y0 + y1 * y1 + y2 * y2))
    y0, y1, y2 = e * y0, e * y1, e * y2
    e = 0.5 * (3.0 - (z0 * z0 + z1 * z1 + z2 * z2))
    return _new(DcmState, ((x0, x1, x2, y0, y1, y2, e * z0, e * z1, e * z2), (oix, oiy, oiz),
                           (fx, fy, fz), (wx, wy, wz), w) + _THESIS_TAIL)


def _startup_average(glp, still_sum, gx, gy, gz, dev, dt, t, still_rate):
    """The start-up gyro average of _update_robust, one sample: (gyro_lp, still_sum, closed)."""
    if glp is None:
        glp = (gx, gy, gz)
    else:
        ag = dt / STILL_TAU if dt < STILL_TAU else 1.0
        glp = (glp[0] + ag * (gx - glp[0]), glp[1] + ag * (gy - glp[1]),
               glp[2] + ag * (gz - glp[2]))
    close = False
    if abs(dev) < 0.1:
        c, q, b, bt = still_sum[0:4], still_sum[4:8], still_sum[8:12], still_sum[12]
        n = c[3] + q[3] + b[3]
        if n >= 10:
            mx = (c[0] + q[0] + b[0]) / n
            my = (c[1] + q[1] + b[1]) / n
            mz = (c[2] + q[2] + b[2]) / n
            close = _norm3(glp[0] - mx, glp[1] - my, glp[2] - mz) > still_rate
        if not close:
            b = (b[0] + gx, b[1] + gy, b[2] + gz, b[3] + 1)
            if t - bt >= STILL_BLOCK:
                c = (c[0] + q[0], c[1] + q[1], c[2] + q[2], c[3] + q[3])
                q, b, bt = b, (0.0, 0.0, 0.0, 0), t
            still_sum = c + q + b + (bt,)
    return glp, still_sum, close


def _startup_bias(still_sum, oix, oiy, oiz, lim):
    """omega_I from a closed start-up average (unchanged if it holds < STILL_MIN samples)."""
    n = still_sum[3]
    if n >= STILL_MIN:
        oix = min(max(-still_sum[0] / n, -lim), lim)
        oiy = min(max(-still_sum[1] / n, -lim), lim)
        oiz = min(max(-still_sum[2] / n, -lim), lim)
    return oix, oiy, oiz


# -- reference implementations (readable; update's robust path must equal _update_robust) -

def _update_thesis(state: DcmState, gyro: Sequence[float], accel: Sequence[float],
                   mag: Optional[Sequence[float]], dt: float,
                   params: DcmParams = DcmParams()) -> DcmState:
    """Thesis drift correction (eq. 3.32-3.49): fixed PI gains on the accel error."""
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

    x0, x1, x2, y0, y1, y2, z0, z1, z2 = _propagate(
        r00, r01, r02, r10, r11, r12, r20, r21, r22, dx, dy, dz, params.second_order)
    return DcmState((x0, x1, x2, y0, y1, y2, z0, z1, z2), (oix, oiy, oiz),
                    (fx, fy, fz), (wx, wy, wz), w)


def _propagate(r00, r01, r02, r10, r11, r12, r20, r21, r22, dx, dy, dz, second_order):
    """Kinematic update of R by the rotation d = omega dt, then orthogonalisation and
    renormalisation (eq. 3.32 and the normalisation step of thesis 3.2); rows as 9 floats."""
    # Kinematics (eq. 3.32): R <- R [[1,-dz,dy],[dz,1,-dx],[-dy,dx,1]]
    a00 = r00 + r01 * dz - r02 * dy
    a01 = r01 - r00 * dz + r02 * dx
    a02 = r02 + r00 * dy - r01 * dx
    a10 = r10 + r11 * dz - r12 * dy
    a11 = r11 - r10 * dz + r12 * dx
    a12 = r12 + r10 * dy - r11 * dx
    if second_order:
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

    return x0, x1, x2, y0, y1, y2, z0, z1, z2


def _update_robust(state, gyro, accel, mag, dt, params):
    """Robust drift correction (see DcmParams): start-up bias, adaptive trust, rate gating."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = state.r
    gx, gy, gz = gyro
    ax, ay, az = accel
    p = params
    t = state.t + dt
    oix, oiy, oiz = state.omega_i
    an = math.sqrt(ax * ax + ay * ay + az * az)
    dev = an / p.gravity - 1.0
    # magnitude weight of the thesis (free fall, gross accelerations)
    wm = 1.0 - abs(dev) / p.accel_weight_band
    wm = 0.0 if wm < 0.0 else (1.0 if wm > 1.0 else wm)
    # Addition 5: each measurement is compared with the attitude at its own time, the
    # gyro-propagated R (I + S(q)), q = (gyro - bias) dt (rows r -> r + r x q); the thesis
    # compares it with R, the attitude one sample earlier.
    qx, qy, qz = (gx + oix) * dt, (gy + oiy) * dt, (gz + oiz) * dt
    c00, c01, c02 = r00 + r01 * qz - r02 * qy, r01 + r02 * qx - r00 * qz, r02 + r00 * qy - r01 * qx
    c10, c11, c12 = r10 + r11 * qz - r12 * qy, r11 + r12 * qx - r10 * qz, r12 + r10 * qy - r11 * qx
    c20, c21, c22 = r20 + r21 * qz - r22 * qy, r21 + r22 * qx - r20 * qz, r22 + r20 * qy - r21 * qx
    # Roll/pitch error e_rp = a_hat x r_z (as in the thesis mode), body frame.
    ex = ey = ez = 0.0
    dlx, dly, dlz = state.align
    vax, vay, vaz = state.align_var
    aj = state.align_j
    if an > 1e-6:
        ux, uy, uz = ax / an, ay / an, az / an
        # misalignment-corrected direction u + d x u, d the significant part of delta
        # (addition 4: sum of squared increments V, a noise-driven walk's variance)
        if p.align_significance != 0.0:
            bx = _significant(dlx, vax, p.align_significance)
            by = _significant(dly, vay, p.align_significance)
            bz = _significant(dlz, vaz, p.align_significance)
        else:
            bx, by, bz = dlx, dly, dlz
        ux, uy, uz = ux + by * uz - bz * uy, uy + bz * ux - bx * uz, uz + bx * uy - by * ux
        ex = uy * c22 - uz * c21
        ey = uz * c20 - ux * c22
        ez = ux * c21 - uy * c20
    al = dt / p.trust_tau if dt < p.trust_tau else 1.0
    vib = state.vib + al * (dev * dev - state.vib)
    # disagreement = the fluctuating part of e_rp (about its low-passed mean): a steady
    # error is the estimate's own (a bias, a bad start) and must be corrected, not distrusted
    mx_, my_, mz_ = state.err_mean
    mx_ += al * (ex - mx_)
    my_ += al * (ey - my_)
    mz_ += al * (ez - mz_)
    dx_, dy_, dz_ = ex - mx_, ey - my_, ez - mz_
    err = state.err + al * (dx_ * dx_ + dy_ * dy_ + dz_ * dz_ - state.err)
    still_n, still_sum, glp = state.still_n, state.still_sum, state.gyro_lp
    kiy = 0.0
    close = False
    if t <= p.startup_time:
        # Start-up: fast P correction, the gyro averaged while still (bias = mean).
        kp_e, ki_e, w = p.kp_startup * wm, 0.0, wm
        if still_n == 0:
            if glp is None:
                glp = (gx, gy, gz)
            else:
                ag = dt / STILL_TAU if dt < STILL_TAU else 1.0
                glp = (glp[0] + ag * (gx - glp[0]), glp[1] + ag * (gy - glp[1]),
                       glp[2] + ag * (gz - glp[2]))
            if abs(dev) < 0.1:      # skip free fall / spin-up samples, do not stop on them
                # still_sum = committed (x, y, z, n), previous block (x, y, z, n), current
                # block (x, y, z, n), current block start [s]. The bias is the mean of the
                # committed blocks: the block before the motion was detected (the low-pass
                # lag, a slow start of motion) is left out.
                c, q, b, bt = still_sum[0:4], still_sum[4:8], still_sum[8:12], still_sum[12]
                n = c[3] + q[3] + b[3]
                if n >= 10:
                    mx = (c[0] + q[0] + b[0]) / n
                    my = (c[1] + q[1] + b[1]) / n
                    mz = (c[2] + q[2] + b[2]) / n
                    close = _norm3(glp[0] - mx, glp[1] - my, glp[2] - mz) > p.still_rate
                if not close:
                    b = (b[0] + gx, b[1] + gy, b[2] + gz, b[3] + 1)
                    if t - bt >= STILL_BLOCK:
                        c = (c[0] + q[0], c[1] + q[1], c[2] + q[2], c[3] + q[3])
                        q, b, bt = b, (0.0, 0.0, 0.0, 0), t
                    still_sum = c + q + b + (bt,)
    else:
        an2, ae2 = p.accel_noise, p.accel_error_ref
        w = wm / (1.0 + vib / (an2 * an2) + err / (ae2 * ae2))
        kp_e = p.kp_min * wm + (p.kp_rp - p.kp_min) * w
        wx, wy, wz = gx + oix, gy + oiy, gz + oiz
        rate = math.sqrt(wx * wx + wy * wy + wz * wz)
        wr = 1.0 - rate / p.ki_rate_band
        wr = 0.0 if wr < 0.0 else wr
        # rate gating in proportion to the distrust: a trusted accelerometer (a stand) keeps
        # the integral of the thesis while rotating
        wr = w + (1.0 - w) * wr
        ki_e = p.ki_rp * w * wr
        kiy = p.ki_yaw * wr
        if p.k_align != 0.0:
            # A body-fixed misalignment delta of the accelerometer, under rotation, needs a
            # correction kp e ~ omega x delta that a constant bias cannot give (it looks
            # like a bias that changes with the rate): delta follows the gradient of |e|^2,
            # d delta/dt = -k_align w (omega x e) / (1 + J / align_info_half), learned as fast
            # as the trust allows at first; as the trusted excitation J = int w |omega|^2 dt
            # grows, the gain falls (as a least-squares estimate of a constant averages ever
            # more samples), so that the accelerometer noise does not keep it wandering.
            aj += w * (wx * wx + wy * wy + wz * wz) * dt
            ka = -p.k_align * w * dt
            if p.align_info_half > 0.0:
                ka /= 1.0 + aj * (1.0 / p.align_info_half)
            la = p.align_limit
            cx, cy = ka * (wy * ez - wz * ey), ka * (wz * ex - wx * ez)
            cz = ka * (wx * ey - wy * ex)
            dlx, dly, dlz = dlx + cx, dly + cy, dlz + cz
            vax, vay, vaz = vax + cx * cx, vay + cy * cy, vaz + cz * cz
            dlx = la if dlx > la else (-la if dlx < -la else dlx)
            dly = la if dly > la else (-la if dly < -la else dly)
            dlz = la if dlz > la else (-la if dlz < -la else dlz)
    if still_n == 0 and (close or t > p.startup_time):
        # the average is closed (motion or end of start-up): it becomes the bias estimate
        n = still_sum[3]
        if n >= STILL_MIN:
            lim = p.integral_limit
            oix = min(max(-still_sum[0] / n, -lim), lim)
            oiy = min(max(-still_sum[1] / n, -lim), lim)
            oiz = min(max(-still_sum[2] / n, -lim), lim)
        still_n = -1
    px, py, pz = kp_e * ex, kp_e * ey, kp_e * ez
    ix, iy, iz = ki_e * ex, ki_e * ey, ki_e * ez

    # Yaw error from the tilt-compensated magnetometer (as in the thesis mode), at the
    # sample's time (addition 5), weighted by the field's agreement with the start-up one
    # (addition 6).
    mref, mdev, mt, mlow = state.mag_ref, state.mag_dev, state.mag_t, state.mag_low
    if mag is not None and p.use_mag:
        mx, my, mz = mag
        hx = c00 * mx + c01 * my + c02 * mz
        hy = c10 * mx + c11 * my + c12 * mz
        hn = math.sqrt(hx * hx + hy * hy)
        if hn > 0.0:
            dec = p.declination
            e_w = (hx * math.cos(dec) - hy * math.sin(dec)) / hn
            mn = math.sqrt(mx * mx + my * my + mz * mz)
            up = (c20 * mx + c21 * my + c22 * mz) / mn
            wmag = 1.0
            n_ref = mref[0]
            if n_ref >= MAG_REF_MIN and t > p.startup_time:
                am = (t - mt) / MAG_TAU
                am = am if am < 1.0 else 1.0
                dn = mdev[0] + am * (mn * n_ref / mref[1] - 1.0 - mdev[0])
                du = mdev[1] + am * (up - mref[2] / n_ref - mdev[1])
                mdev = (dn, du)
                wmag = 1.0 / (1.0 + (dn * dn + du * du) / (p.mag_error_ref * p.mag_error_ref))
                mlow = mlow + (t - mt) if wmag < 0.5 else 0.0
                if mlow > MAG_RECOVER_S:       # it stayed: the field, learned again
                    mref, mdev, mlow = (0.0, 0.0, 0.0), (0.0, 0.0), 0.0
            else:       # the reference: the start-up phase's field (at least MAG_REF_MIN)
                mref = (n_ref + 1, mref[1] + mn, mref[2] + up)
            mt = t
            kpy, kiy = p.kp_yaw * wmag * e_w, kiy * wmag * e_w
            px += kpy * c20
            py += kpy * c21
            pz += kpy * c22
            ix += kiy * c20
            iy += kiy * c21
            iz += kiy * c22

    lim = p.integral_limit
    oix += ix * dt
    oiy += iy * dt
    oiz += iz * dt
    oix = lim if oix > lim else (-lim if oix < -lim else oix)
    oiy = lim if oiy > lim else (-lim if oiy < -lim else oiy)
    oiz = lim if oiz > lim else (-lim if oiz < -lim else oiz)
    wx, wy, wz = gx + oix, gy + oiy, gz + oiz
    x0, x1, x2, y0, y1, y2, z0, z1, z2 = _propagate(
        r00, r01, r02, r10, r11, r12, r20, r21, r22,
        (wx + px) * dt, (wy + py) * dt, (wz + pz) * dt, p.second_order)
    return DcmState((x0, x1, x2, y0, y1, y2, z0, z1, z2), (oix, oiy, oiz), (ax, ay, az),
                    (wx, wy, wz), w, t, vib, err, glp, still_sum, still_n, (dlx, dly, dlz),
                    (mx_, my_, mz_), aj, (vax, vay, vaz), mref, mdev, mt, mlow)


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


def mag_trust(state: DcmState, params: DcmParams = DcmParams()) -> float:
    """The magnetometer trust of robust addition 6 after the state's last field sample (1
    while the field reference is being learned, and in thesis mode)."""
    if params.mode == 'thesis' or state.mag_ref[0] < MAG_REF_MIN:
        return 1.0
    dn, du = state.mag_dev
    return 1.0 / (1.0 + (dn * dn + du * du) / (params.mag_error_ref * params.mag_error_ref))


def gyro_bias(state: DcmState) -> np.ndarray:
    """Gyro bias estimate [rad/s] (= -integral term)."""
    return -np.array(state.omega_i, dtype=float)


def euler_zyx(r) -> tuple:
    """(roll, pitch, yaw) [rad] of a body -> world rotation (9 floats or 3x3)."""
    return tuple(float(a) for a in rotations.rotation_to_euler(np.reshape(r, (3, 3))))


# Rotations are quad_common.rotations (w-first); these names stay for the bench scripts
# (bench/bench_attitude*.py, bench/bench_vslam_gyro.py) that still call them.
matrix_from_euler = rotations.euler_to_rotation


def quat_from_matrix(r) -> np.ndarray:
    """Deprecated (x, y, z, w order): quad_common.rotations.from_rotation is w-first."""
    return rotations.to_xyzw(rotations.from_rotation(np.reshape(r, (3, 3))))


def matrix_from_quat(q) -> np.ndarray:
    """Deprecated (x, y, z, w order): quad_common.rotations.to_rotation is w-first."""
    return rotations.to_rotation(rotations.normalize(rotations.from_xyzw(q)))


def load_kernel():
    """The compiled robust step (dcm_kernel.step), or None without numba. The first call
    imports numba and loads (the first time ever: compiles) the kernel, ~1-4 s: a node calls
    it at start-up, not on its first sample."""
    from . import dcm_kernel
    return dcm_kernel.step


class DcmFilter:
    """``update`` with the state held in place: the same estimate, several times faster.

    ``f = DcmFilter(state, params); f.update(gyro, accel, mag, dt)`` per sample (arguments
    as ``update``'s); ``f.state`` is the DcmState, ``f.r`` the rotation (9 floats, row-major;
    a live view, copy it to keep it). In robust mode with numba installed each update is one
    call of the compiled ``dcm_kernel.step`` on a flat state array; otherwise (thesis mode,
    parameters the fast path cannot take, no numba) ``update`` runs.
    """

    def __init__(self, state: DcmState, params: DcmParams = DcmParams()):
        self.params = params
        fast = getattr(params, '_fast', None)
        self._step = load_kernel() if fast is not None else None
        if self._step is None:
            self._state = state
            return
        from . import dcm_kernel
        self._fields = dcm_kernel.fields
        self._k = np.array(fast + (params.kp_startup, params.still_rate), dtype=float)
        self._s = dcm_kernel.pack(state)

    @property
    def compiled(self) -> bool:
        """True if the updates run the compiled kernel."""
        return self._step is not None

    def update(self, gyro, accel, mag, dt) -> None:
        if self._step is None:
            self._state = update(self._state, gyro, accel, mag, dt, self.params)
            return
        gx, gy, gz = gyro
        ax, ay, az = accel
        if mag is None:
            self._step(self._s, self._k, gx, gy, gz, ax, ay, az, 0.0, 0.0, 0.0, False, dt)
        else:
            mx, my, mz = mag
            self._step(self._s, self._k, gx, gy, gz, ax, ay, az, mx, my, mz, True, dt)

    @property
    def r(self):
        return self._s[0:9] if self._step is not None else self._state.r

    @property
    def state(self) -> DcmState:
        if self._step is None:
            return self._state
        return _new(DcmState, self._fields(self._s))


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
    rs = np.empty((n, 12))
    f = DcmFilter(state, params)
    live = f._s[0:12] if f.compiled else None      # R and omega_I
    for k in range(n):
        f.update(g_l[k], a_l[k], m_l[k], float(dts[k]))
        if live is not None:
            rs[k] = live
        else:
            st = f.state
            rs[k, :9], rs[k, 9:] = st.r, st.omega_i
    return rs[:, :9].reshape(n, 3, 3), -rs[:, 9:], f.state
