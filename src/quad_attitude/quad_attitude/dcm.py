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

``DcmFilter`` is the estimator, written with plain floats: for 3x3 matrices that is several
times faster per sample in CPython than small numpy arrays. Its state is an immutable
``DcmState`` with the robust mode's parts named (``StartupAverage``, ``AccelTrust``,
``Misalignment``, ``MagReference``); ``update(state, gyro, accel, mag, dt, params) -> state``
is one step of it that never mutates its input.
"""
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np
from quad_common import contract
from quad_common import rotations

G0 = contract.STANDARD_GRAVITY  # [m/s^2]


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
    # 'thesis': eq. 3.32-3.49 (fixed PI gains, per-sample magnitude weight).
    # 'robust' (default): the thesis DCM (same kinematics, renormalisation and PI drift
    # correction) with these parts, each a function of DcmFilter's robust correction:
    #   * start-up bias (_startup_average, _startup_bias): during the first `startup_time` s
    #     the gyro is averaged while the vehicle is still (the mean is the bias, used as the
    #     initial omega_I) and the attitude is pulled to the accelerometer with `kp_startup`;
    #   * adaptive accelerometer trust (_trust_statistics): w = 1 / (1 + v / accel_noise^2 +
    #     c / accel_error_ref^2) with v the low-passed (|a|/g - 1)^2 (vibration, thrust
    #     changes) and c the low-passed fluctuation of e_rp (disagreement of the
    #     accelerometer with the gyro-propagated attitude: manoeuvres, thrust-only
    #     accelerometer in flight); both over `trust_tau`. kp_eff = kp_min + (kp_rp - kp_min)
    #     w: in flight the accelerometer is a slow reference, at rest or on a stand a fast one;
    #   * rate gating of the bias integral (_rate_gate): ki_eff = ki_rp w (w + (1 - w)(1 -
    #     |omega| / ki_rate_band)+), so with a distrusted accelerometer the bias is learned
    #     when the vehicle is not rotating;
    #   * accelerometer misalignment (_adapt_misalignment, _accel_error): a small body-fixed
    #     rotation delta (|delta_i| <= align_limit); the measured direction is corrected to
    #     u + delta x u and delta adapts with -k_align w (omega x e_rp) / (1 + J /
    #     align_info_half), observable once the vehicle rotates; J = integral of w |omega|^2
    #     dt, the trusted excitation seen so far: a constant is learned fast at first, then
    #     averaged ever more finely. Each axis is applied in proportion to its significance,
    #     delta_i^2 / (delta_i^2 + align_significance V_i), V_i the sum of the squared
    #     increments of delta_i (the variance the estimate would have if they were noise
    #     alone): an aligned sensor's estimate, a random walk, is not applied, a real
    #     misalignment (the increments add up coherently, delta_i^2 >> V_i) is;
    #   * measurements at their own time (_rows_at): e_rp and the magnetometer error use
    #     R (I + S(omega dt)), the gyro-propagated attitude at the sample's stamp (the thesis
    #     compares it with the attitude one sample earlier, an error of omega dt that the P
    #     gain then follows);
    #   * magnetometer trust (_mag_reference): the field's magnitude and its angle to the
    #     vertical are the Earth's, constant where the vehicle flies; their means over the
    #     start-up phase are the reference, and the yaw correction is weighted by
    #     1 / (1 + d / mag_error_ref^2), d = the squared deviations of |m| / |m_ref| - 1 and of
    #     the vertical component of the unit field, each low-passed over MAG_TAU: a
    #     disturbance (motor currents, iron nearby) is not followed, the yaw holds on the
    #     gyro meanwhile. A field that stays different (trust below 1/2) for MAG_RECOVER_S is
    #     the field: the reference is learned again (a start-up next to iron, a new site).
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


MODES = ('robust', 'thesis')
STILL_TAU = 0.1         # gyro low-pass time constant of the stillness test [s]
STILL_MIN = 40          # samples needed for a start-up bias estimate [-]
STILL_BLOCK = 0.25      # block length of the start-up average [s]
MAG_REF_MIN = 40        # magnetometer samples of the field reference (and the start-up) [-]
MAG_TAU = 0.1           # low-pass time constant of the field deviations [s]
MAG_RECOVER_S = 30.0    # trust below 1/2 this long: the field reference is learned again [s]

_ZERO3 = (0.0, 0.0, 0.0)
_EMPTY_SUM = (0.0, 0.0, 0.0, 0)


class StartupAverage(NamedTuple):
    """The gyro average of the start-up phase (robust mode): its mean is the bias.

    Sums (x, y, z, n) in blocks of STILL_BLOCK: the mean is that of the committed blocks and
    the previous one; the current block is left out when the motion is detected (the low-pass
    lag, a slow start of motion)."""

    gyro_lp: tuple = None           # low-passed gyro of the stillness test [rad/s]
    committed: tuple = _EMPTY_SUM   # sums of the committed blocks [rad/s, count]
    previous: tuple = _EMPTY_SUM    # sums of the previous block
    current: tuple = _EMPTY_SUM     # sums of the current block
    current_start: float = 0.0      # start of the current block (DcmState.t) [s]
    open: bool = True               # False once the average became the bias estimate


class AccelTrust(NamedTuple):
    """Statistics of the adaptive accelerometer trust (robust mode)."""

    vib: float = 0.0                # low-passed (|a|/g - 1)^2 [-]
    err: float = 0.0                # low-passed |e_rp - err_mean|^2 [rad^2]
    err_mean: tuple = _ZERO3        # low-passed e_rp [rad]


class Misalignment(NamedTuple):
    """The accelerometer misalignment estimate (robust mode)."""

    delta: tuple = _ZERO3           # small body-fixed rotation [rad]
    excitation: float = 0.0         # J = integral of w |omega|^2 dt [rad^2/s]
    var: tuple = _ZERO3             # sums of the squared increments of delta [rad^2]


class MagReference(NamedTuple):
    """The start-up magnetic field and the deviations from it (robust mode)."""

    n: int = 0                      # samples in the reference
    sum_norm: float = 0.0           # sum of |m| [field unit]
    sum_up: float = 0.0             # sum of the vertical component of m / |m| [-]
    dev: tuple = (0.0, 0.0)         # low-passed |m| / |m_ref| - 1, vertical deviation [-]
    t: float = 0.0                  # time of the last sample (DcmState.t) [s]
    low_time: float = 0.0           # time the trust has been below 1/2 [s]


class DcmState(NamedTuple):
    """Estimator state (immutable)."""

    r: tuple             # rotation body -> world, row-major 9 floats [-]
    omega_i: tuple       # integral term of the drift PI = -gyro bias estimate [rad/s]
    accel_f: tuple       # accelerometer (low-pass filtered in thesis mode), body [m/s^2]
    omega: tuple         # last drift-corrected angular rate, body [rad/s]
    accel_weight: float  # last accelerometer weight [-] (robust mode: the trust w)
    t: float = 0.0       # time since the start [s]
    # robust mode only (defaults: start of the start-up phase)
    startup: StartupAverage = StartupAverage()
    trust: AccelTrust = AccelTrust()
    align: Misalignment = Misalignment()
    mag: MagReference = MagReference()


def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _clamp(v, lim):
    return lim if v > lim else (-lim if v < -lim else v)


def _significant(d, v, sig):
    """An estimate d with noise variance bound v, applied in proportion to its significance:
    d * d^2 / (d^2 + sig v) (the misalignment estimate)."""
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
                    tuple(float(v) for v in accel_f), _ZERO3, 1.0)


class DcmFilter:
    """The DCM estimator of a stream of samples.

    ``f = DcmFilter(state, params)``, then ``f.update(gyro, accel, mag, dt)`` per sample:
    gyro [rad/s], accel [m/s^2] (specific force), mag [any unit] in body axes, ``mag = None``
    to skip the yaw correction, ``dt > 0`` [s], inputs finite (``sample_problem``).
    ``f.state`` is the DcmState after the last sample (immutable: each update replaces it),
    ``f.r`` its rotation.

    Each update is the drift correction of the mode (``_thesis_correction`` or
    ``_robust_correction``: the PI rates omega_P, omega_I) followed by the kinematics
    (``_propagate``, eq. 3.32) with ``omega = gyro + omega_I + omega_P``.
    """

    def __init__(self, state: DcmState, params: DcmParams = DcmParams()):
        self.params = params
        self.state = state
        self._correction = (self._thesis_correction if params.mode == 'thesis'
                            else self._robust_correction)

    @property
    def r(self) -> tuple:
        return self.state.r

    def update(self, gyro, accel, mag, dt) -> None:
        s = self.state
        (oix, oiy, oiz), accel_f, w, parts, (px, py, pz) = self._correction(
            s, gyro, accel, mag, dt)
        gx, gy, gz = gyro
        wx, wy, wz = gx + oix, gy + oiy, gz + oiz     # drift-corrected gyro (bias removed)
        d = ((wx + px) * dt, (wy + py) * dt, (wz + pz) * dt)
        self.state = DcmState(_propagate(s.r, d, self.params.second_order), (oix, oiy, oiz),
                              accel_f, (wx, wy, wz), w, s.t + dt, *parts)

    # -- thesis mode (eq. 3.33-3.49) -----------------------------------------------------
    def _thesis_correction(self, s, gyro, accel, mag, dt):
        """Fixed PI gains on the accelerometer and magnetometer errors, both against the
        attitude of the previous sample. Returns (omega_I, accel_f, the accelerometer weight,
        the robust parts unchanged, omega_P)."""
        p = self.params
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = s.r
        ax, ay, az = accel
        # Accelerometer low-pass filter (first order, exact discretisation).
        fx, fy, fz = s.accel_f
        tau = p.accel_lpf_tau
        if tau > 0.0:
            alpha = 1.0 - math.exp(-dt / tau)
            fx += alpha * (ax - fx)
            fy += alpha * (ay - fy)
            fz += alpha * (az - fz)
        else:
            fx, fy, fz = ax, ay, az
        # Accelerometer weight from the raw magnitude: backs off under acceleration.
        an = _norm3(ax, ay, az)
        w = 1.0 - abs(1.0 - an / p.gravity) / p.accel_weight_band
        w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
        # Roll/pitch error e_rp = a_hat x r_z (= r_z x g_ref, g_ref = -a_hat), body frame.
        ex = ey = ez = 0.0
        fn = _norm3(fx, fy, fz)
        if w > 0.0 and fn > 1e-6:
            ux, uy, uz = fx / fn, fy / fn, fz / fn
            ex = (uy * r22 - uz * r21) * w
            ey = (uz * r20 - ux * r22) * w
            ez = (ux * r21 - uy * r20) * w
        kp, ki = p.kp_rp, p.ki_rp
        px, py, pz = kp * ex, kp * ey, kp * ez
        ix, iy, iz = ki * ex, ki * ey, ki * ez
        # Yaw error from the tilt-compensated magnetometer.
        if mag is not None and p.use_mag:
            mx, my, mz = mag
            hx = r00 * mx + r01 * my + r02 * mz   # field in world (ENU), horizontal part
            hy = r10 * mx + r11 * my + r12 * mz
            hn = math.sqrt(hx * hx + hy * hy)
            if hn > 0.0:
                cx, cy = math.sin(p.declination), math.cos(p.declination)  # magnetic north
                e_w = (hx * cy - hy * cx) / hn     # z of h_meas x h_ref = sin(error)
                # world z error into body: e_w * r_z
                kpy, kiy = p.kp_yaw * e_w, p.ki_yaw * e_w
                px += kpy * r20
                py += kpy * r21
                pz += kpy * r22
                ix += kiy * r20
                iy += kiy * r21
                iz += kiy * r22
        lim = p.integral_limit
        oix, oiy, oiz = s.omega_i
        oi = (min(max(oix + ix * dt, -lim), lim), min(max(oiy + iy * dt, -lim), lim),
              min(max(oiz + iz * dt, -lim), lim))
        return oi, (fx, fy, fz), w, (s.startup, s.trust, s.align, s.mag), (px, py, pz)

    # -- robust mode (DcmParams: the thesis's PI with its named parts) ---------------------
    def _robust_correction(self, s, gyro, accel, mag, dt):
        """The robust drift correction (see DcmParams). Returns (omega_I, accel_f, the trust w,
        the robust parts (StartupAverage, AccelTrust, Misalignment, MagReference), omega_P)."""
        p = self.params
        t = s.t + dt
        oi = s.omega_i
        an = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
        dev = an / p.gravity - 1.0
        # magnitude weight of the thesis (free fall, gross accelerations)
        wm = 1.0 - abs(dev) / p.accel_weight_band
        wm = 0.0 if wm < 0.0 else (1.0 if wm > 1.0 else wm)
        # measurements at their own time: the rows of R (I + S(q)), q = (gyro - bias) dt
        q = ((gyro[0] + oi[0]) * dt, (gyro[1] + oi[1]) * dt, (gyro[2] + oi[2]) * dt)
        east, north, up = _rows_at(s.r, q)
        e = _accel_error(accel, an, s.align, up, p.align_significance)
        trust = _trust_statistics(s.trust, dev, e, dt, p.trust_tau)
        startup, align = s.startup, s.align
        closed = False
        ki_yaw = 0.0
        if t <= p.startup_time:
            # start-up: fast P correction, no integral, the still gyro averaged
            kp, ki, w = p.kp_startup * wm, 0.0, wm
            if startup.open:
                startup, closed = _startup_average(startup, gyro, dev, dt, t, p.still_rate)
        else:
            w = wm / (1.0 + trust.vib / (p.accel_noise * p.accel_noise)
                      + trust.err / (p.accel_error_ref * p.accel_error_ref))
            kp = p.kp_min * wm + (p.kp_rp - p.kp_min) * w
            rate = (gyro[0] + oi[0], gyro[1] + oi[1], gyro[2] + oi[2])
            gate = _rate_gate(rate, w, p.ki_rate_band)
            ki = p.ki_rp * w * gate
            ki_yaw = p.ki_yaw * gate
            if p.k_align != 0.0:
                align = _adapt_misalignment(align, w, rate, e, dt, p)
        if startup.open and (closed or t > p.startup_time):
            oi = _startup_bias(startup, oi, p.integral_limit)
            startup = startup._replace(open=False)
        ex, ey, ez = e
        px, py, pz = kp * ex, kp * ey, kp * ez
        ix, iy, iz = ki * ex, ki * ey, ki * ez
        magref = s.mag
        if mag is not None and p.use_mag:
            hx = east[0] * mag[0] + east[1] * mag[1] + east[2] * mag[2]
            hy = north[0] * mag[0] + north[1] * mag[1] + north[2] * mag[2]
            hn = math.sqrt(hx * hx + hy * hy)
            if hn > 0.0:
                dec = p.declination
                e_w = (hx * math.cos(dec) - hy * math.sin(dec)) / hn
                magref, wmag = _mag_reference(magref, mag, up, t, t > p.startup_time,
                                              p.mag_error_ref)
                kpy, kiy = p.kp_yaw * wmag * e_w, ki_yaw * wmag * e_w
                px += kpy * up[0]
                py += kpy * up[1]
                pz += kpy * up[2]
                ix += kiy * up[0]
                iy += kiy * up[1]
                iz += kiy * up[2]
        lim = p.integral_limit
        oi = (_clamp(oi[0] + ix * dt, lim), _clamp(oi[1] + iy * dt, lim),
              _clamp(oi[2] + iz * dt, lim))
        return oi, tuple(accel), w, (startup, trust, align, magref), (px, py, pz)


def _rows_at(r, q):
    """The rows of R (I + S(q)) (r -> r + r x q): the attitude a small rotation q later."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    qx, qy, qz = q
    return ((r00 + r01 * qz - r02 * qy, r01 + r02 * qx - r00 * qz, r02 + r00 * qy - r01 * qx),
            (r10 + r11 * qz - r12 * qy, r11 + r12 * qx - r10 * qz, r12 + r10 * qy - r11 * qx),
            (r20 + r21 * qz - r22 * qy, r21 + r22 * qx - r20 * qz, r22 + r20 * qy - r21 * qx))


def _accel_error(accel, an, align, up, significance):
    """Roll/pitch error e_rp = (u + b x u) x r_z, u = a / |a|, b the significant part of the
    misalignment estimate (zero without a direction)."""
    if an <= 1e-6:
        return _ZERO3
    ux, uy, uz = accel[0] / an, accel[1] / an, accel[2] / an
    bx, by, bz = align.delta
    if significance != 0.0:
        vx, vy, vz = align.var
        bx = _significant(bx, vx, significance)
        by = _significant(by, vy, significance)
        bz = _significant(bz, vz, significance)
    u = (ux + by * uz - bz * uy, uy + bz * ux - bx * uz, uz + bx * uy - by * ux)
    return _cross(u, up)


def _trust_statistics(trust, dev, e, dt, tau):
    """Adaptive accelerometer trust: vibration (|a|/g - 1)^2 and the fluctuating part of
    e_rp about its low-passed mean (a steady error is the estimate's own, a bias or a bad
    start, and must be corrected, not distrusted), both low-passed over tau."""
    al = dt / tau if dt < tau else 1.0
    vib = trust.vib + al * (dev * dev - trust.vib)
    mx, my, mz = trust.err_mean
    mx += al * (e[0] - mx)
    my += al * (e[1] - my)
    mz += al * (e[2] - mz)
    dx, dy, dz = e[0] - mx, e[1] - my, e[2] - mz
    err = trust.err + al * (dx * dx + dy * dy + dz * dz - trust.err)
    return AccelTrust(vib, err, (mx, my, mz))


def _rate_gate(rate, w, band):
    """The bias integral's gate: with a distrusted accelerometer the bias is learned when the
    vehicle is not rotating; a trusted one (a stand) keeps the thesis's integral."""
    g = 1.0 - math.sqrt(rate[0] * rate[0] + rate[1] * rate[1] + rate[2] * rate[2]) / band
    g = 0.0 if g < 0.0 else g
    return w + (1.0 - w) * g


def _adapt_misalignment(align, w, rate, e, dt, p):
    """A body-fixed misalignment delta of the accelerometer, under rotation, needs a
    correction kp e ~ omega x delta that a constant bias cannot give (it looks like a bias
    that changes with the rate): delta follows the gradient of |e|^2,
    d delta/dt = -k_align w (omega x e) / (1 + J / align_info_half), learned as fast as the
    trust allows at first; as the trusted excitation J grows the gain falls (as a
    least-squares estimate of a constant averages ever more samples)."""
    wx, wy, wz = rate
    aj = align.excitation + w * (wx * wx + wy * wy + wz * wz) * dt
    ka = -p.k_align * w * dt
    if p.align_info_half > 0.0:
        ka /= 1.0 + aj * (1.0 / p.align_info_half)
    cx, cy, cz = _cross(rate, e)
    cx, cy, cz = ka * cx, ka * cy, ka * cz
    dx, dy, dz = align.delta
    vx, vy, vz = align.var
    la = p.align_limit
    return Misalignment((_clamp(dx + cx, la), _clamp(dy + cy, la), _clamp(dz + cz, la)), aj,
                        (vx + cx * cx, vy + cy * cy, vz + cz * cz))


def _startup_average(avg, gyro, dev, dt, t, still_rate):
    """One sample of the start-up gyro average: (StartupAverage, closed by motion)."""
    gx, gy, gz = gyro
    glp = avg.gyro_lp
    if glp is None:
        glp = (gx, gy, gz)
    else:
        ag = dt / STILL_TAU if dt < STILL_TAU else 1.0
        glp = (glp[0] + ag * (gx - glp[0]), glp[1] + ag * (gy - glp[1]),
               glp[2] + ag * (gz - glp[2]))
    if abs(dev) >= 0.1:     # free fall / spin-up samples: skipped, they do not stop it
        return avg._replace(gyro_lp=glp), False
    c, q, b, bt = avg.committed, avg.previous, avg.current, avg.current_start
    n = c[3] + q[3] + b[3]
    if n >= 10:
        mean = ((c[0] + q[0] + b[0]) / n, (c[1] + q[1] + b[1]) / n, (c[2] + q[2] + b[2]) / n)
        if _norm3(glp[0] - mean[0], glp[1] - mean[1], glp[2] - mean[2]) > still_rate:
            return avg._replace(gyro_lp=glp), True
    b = (b[0] + gx, b[1] + gy, b[2] + gz, b[3] + 1)
    if t - bt >= STILL_BLOCK:
        c = (c[0] + q[0], c[1] + q[1], c[2] + q[2], c[3] + q[3])
        q, b, bt = b, _EMPTY_SUM, t
    return StartupAverage(glp, c, q, b, bt, True), False


def _startup_bias(avg, omega_i, lim):
    """omega_I = -(mean of the committed blocks), unchanged below STILL_MIN samples."""
    c = avg.committed
    n = c[3]
    if n < STILL_MIN:
        return omega_i
    return tuple(min(max(-c[i] / n, -lim), lim) for i in range(3))


def _mag_reference(ref, mag, up, t, learned_phase, error_ref):
    """The field against its start-up reference: (MagReference, yaw correction weight).

    The magnitude and the angle to the vertical of the Earth's field are constant where the
    vehicle flies; their means over the start-up phase are the reference, and the deviations
    (each low-passed over MAG_TAU: the noise averaged, a disturbance kept) weight the yaw
    correction by 1 / (1 + d / error_ref^2). A field that stays different (weight below 1/2)
    for MAG_RECOVER_S is the field: the reference is learned again."""
    mx, my, mz = mag
    mn = math.sqrt(mx * mx + my * my + mz * mz)
    vert = (up[0] * mx + up[1] * my + up[2] * mz) / mn
    if ref.n >= MAG_REF_MIN and learned_phase:
        am = (t - ref.t) / MAG_TAU
        am = am if am < 1.0 else 1.0
        dn = ref.dev[0] + am * (mn * ref.n / ref.sum_norm - 1.0 - ref.dev[0])
        du = ref.dev[1] + am * (vert - ref.sum_up / ref.n - ref.dev[1])
        wmag = 1.0 / (1.0 + (dn * dn + du * du) / (error_ref * error_ref))
        low = ref.low_time + (t - ref.t) if wmag < 0.5 else 0.0
        if low > MAG_RECOVER_S:
            return MagReference(t=t), wmag
        return MagReference(ref.n, ref.sum_norm, ref.sum_up, (dn, du), t, low), wmag
    return MagReference(ref.n + 1, ref.sum_norm + mn, ref.sum_up + vert, ref.dev, t,
                        ref.low_time), 1.0


def _propagate(r, d, second_order):
    """Kinematic update of R by the rotation d = omega dt, then orthogonalisation and
    renormalisation (eq. 3.32 and the normalisation step of thesis 3.2); rows as 9 floats."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    dx, dy, dz = d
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
    return (x0, x1, x2, y0, y1, y2, k * z0, k * z1, k * z2)


def update(state: DcmState, gyro: Sequence[float], accel: Sequence[float],
           mag: Optional[Sequence[float]], dt: float,
           params: DcmParams = DcmParams()) -> DcmState:
    """One DCM step (DcmFilter.update) on an immutable state: returns the new state."""
    f = DcmFilter(state, params)
    f.update(gyro, accel, mag, dt)
    return f.state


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
    """The magnetometer trust after the state's last field sample (1 while the field reference
    is being learned, and in thesis mode)."""
    if params.mode == 'thesis' or state.mag.n < MAG_REF_MIN:
        return 1.0
    dn, du = state.mag.dev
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
    f = DcmFilter(state, params)
    for k in range(n):
        f.update(g_l[k], a_l[k], m_l[k], float(dts[k]))
        rs[k] = f.state.r
        bias[k] = f.state.omega_i
    return rs.reshape(n, 3, 3), -bias, f.state
