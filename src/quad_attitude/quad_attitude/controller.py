"""Two-loop PID attitude controller (ArduCopter NG stable mode) and '+' mixer (thesis §3.3-3.4).

Per axis (roll, pitch, yaw), outer angle loop then inner rate loop:

    e        = ref - angle                      (yaw error wrapped to [-pi, pi))
    rate_cmd = Kp e + Ki integral(e dt)         (clamped to +-rate_limit)
    u        = Kd (rate_cmd - omega)            (clamped to +-u_limit)

**Physical meaning of u.** ``u`` is a force-equivalent torque input [N]: the body torque
about the axis is ``l u``. For roll and pitch it is exactly the thesis's U2 / U3 (a thrust
difference, ``U2 = b (Omega4^2 - Omega2^2)``), so the linear plant is
``phi_ddot = (l / Ixx) u`` and the closed loop is

    G(s) = (Kp Kd A s + Ki Kd A) / (s^3 + Kd A s^2 + Kp Kd A s + Ki Kd A),   A = l / I

(thesis eq. for G(s), §4 of the digest). Yaw uses the same form, ``tau_z = l u_yaw``, so one
``A = l / I`` holds on every axis, which is what the thesis's gain tables assume.

**Mixer** ('+' frame, rotors 1 front, 2 right, 3 rear, 4 left; thesis model §2):

    roll torque   l b (Omega4^2 - Omega2^2) = l u_roll
    pitch torque  l b (Omega3^2 - Omega1^2) = l u_pitch
    yaw torque    d (-Omega1^2 + Omega2^2 - Omega3^2 + Omega4^2) = l u_yaw
    thrust        b sum(Omega_i^2) = U1

with Omega in rpm and b [N/rpm^2], d [N m/rpm^2]. Omega^2 -> PWM uses the inverse of the
measured motor map ``Omega[rpm] = 9.829 PWM - 9463`` (Table 3.1 fit). The collective comes
from the throttle stick through the same map (the stick pulse is the collective motor pulse,
as in ArduCopter NG).

**Motor limits.** When a rotor would leave [idle, max] (max = the lower of ``pwm_max`` and
``rpm_max``), the collective is shifted so that the
roll/pitch/yaw differentials are kept. If the differential itself is wider than the motor
range, yaw authority is reduced first, then roll/pitch are scaled together.

**RC map.** ``angle_ref = sign (pulse - 1500) / 500 * max_angle`` for roll (ch 1) and pitch
(ch 2); positive pulses give positive FLU angles (roll right-side down, pitch nose down) unless
the sign is reversed. Yaw (ch 4) has two modes: ``heading`` (default; absolute heading
reference ``yaw_center + sign (pulse - 1500)/500 * yaw_max_angle``, used for RC yaw reference
steps) and ``rate`` (ArduCopter stable mode: the stick commands a yaw rate that is integrated
into the heading reference, starting from the heading at arming). Throttle (ch 3) at or below
``throttle_cutoff_us`` means disarmed: every motor at ``pwm_min`` and integrators reset.
"""
from dataclasses import dataclass, field
import math
from typing import NamedTuple, Sequence, Tuple

import numpy as np
from quad_common.contract import (RC_CENTER_US, RC_HALF_RANGE_US, RC_PITCH, RC_ROLL,
                                  RC_YAW)

AXES = ('roll', 'pitch', 'yaw')


@dataclass(frozen=True)
class AxisGains:
    """Gains and limits of one axis."""

    kp: float                 # angle -> rate gain [1/s]
    ki: float                 # angle integral gain [1/s^2]
    kd: float                 # rate error -> u gain [N s/rad]
    i_limit: float = 0.5      # clamp of Ki * integral(e) [rad/s]
    rate_limit: float = 4.0   # clamp of the rate command [rad/s]
    u_limit: float = 3.0      # clamp of u [N]


# Thesis Table 3.4 (design 2, flown) and Table 3.3 (design 1).
TABLE_34 = {'roll': AxisGains(4.45, 0.65, 1.46), 'pitch': AxisGains(4.45, 0.65, 1.61),
            'yaw': AxisGains(4.45, 0.65, 2.50)}
TABLE_33 = {'roll': AxisGains(9.8, 58.0, 1.75), 'pitch': AxisGains(9.8, 58.0, 1.92),
            'yaw': AxisGains(9.8, 58.0, 2.98)}


@dataclass(frozen=True)
class VehicleParams:
    """Rotor and motor constants (thesis Table 3.1/3.2)."""

    b: float = 1.42e-7           # thrust coefficient [N/rpm^2]
    d: float = 1.05e-8           # drag (yaw) coefficient [N m/rpm^2]
    arm: float = 0.211           # rotor arm length l [m]
    map_slope: float = 9.829     # motor map Omega = slope PWM + offset [rpm/us]
    map_offset: float = -9463.0  # [rpm]
    pwm_min: int = 1000          # stopped / disarmed pulse [us]
    pwm_idle: int = 1100         # lowest pulse while armed (rotors keep spinning) [us]
    pwm_max: int = 2000          # highest pulse [us]
    rpm_max: float = 9900.0      # rotor speed limit (890 kV x 11.1 V, no load) [rpm]

    def omega_sq(self, pwm) -> np.ndarray:
        """Omega^2 [rpm^2] for a pulse [us] (0 below the map's zero)."""
        om = np.maximum(self.map_slope * np.asarray(pwm, dtype=float) + self.map_offset, 0.0)
        return om * om

    def pwm(self, omega_sq) -> np.ndarray:
        """Pulse [us, float] for Omega^2 [rpm^2] (inverse motor map)."""
        om = np.sqrt(np.maximum(np.asarray(omega_sq, dtype=float), 0.0))
        return (om - self.map_offset) / self.map_slope


@dataclass(frozen=True)
class ControllerParams:
    """Controller configuration."""

    gains: dict = field(default_factory=lambda: dict(TABLE_34))   # axis name -> AxisGains
    vehicle: VehicleParams = VehicleParams()
    max_angle: float = math.radians(20.0)       # roll/pitch reference at 500 us deflection [rad]
    yaw_mode: str = 'heading'                   # 'heading' (absolute) or 'rate'
    yaw_max_angle: float = math.radians(90.0)   # heading mode: reference at 500 us [rad]
    yaw_center: float = 0.0                     # heading mode: reference at 1500 us [rad]
    yaw_rate_max: float = math.radians(90.0)    # rate mode: rate at 500 us [rad/s]
    rc_sign: Tuple[float, float, float] = (1.0, 1.0, 1.0)   # roll, pitch, yaw stick signs
    rc_center_us: float = RC_CENTER_US         # stick centre [us]
    throttle_cutoff_us: float = 1040.0          # throttle <= this: disarmed [us]


class ControllerState(NamedTuple):
    """Controller memory (immutable)."""

    integral: tuple = (0.0, 0.0, 0.0)   # integral of the angle error per axis [rad s]
    yaw_ref: float = 0.0                # rate mode: integrated heading reference [rad]
    armed: bool = False


class ControlOutput(NamedTuple):
    pwm_us: tuple        # rotor 1..4 pulses [us, int]
    armed: bool
    u: tuple             # roll, pitch, yaw force-equivalent torque input after clamp [N]
    rate_cmd: tuple      # rate commands [rad/s]
    error: tuple         # angle errors ref - angle [rad]


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clamp(x, lim):
    return -lim if x < -lim else (lim if x > lim else x)


def axis_step(e: float, omega: float, integral: float, g: AxisGains, dt: float):
    """One axis of the two-loop PID. Returns (u [N], new integral [rad s], rate_cmd [rad/s])."""
    integral = integral + e * dt
    if g.ki > 0.0:   # anti-windup: |Ki * integral| <= i_limit
        lim = g.i_limit / g.ki
        integral = _clamp(integral, lim)
    else:
        integral = 0.0
    rate_cmd = _clamp(g.kp * e + g.ki * integral, g.rate_limit)
    u = _clamp(g.kd * (rate_cmd - omega), g.u_limit)
    return u, integral, rate_cmd


# -- RC ------------------------------------------------------------------------------------

def stick(pulse_us: float, params: ControllerParams) -> float:
    """Stick deflection in [-1, 1] from a pulse [us]."""
    return max(-1.0, min(1.0, (float(pulse_us) - params.rc_center_us) / RC_HALF_RANGE_US))


def rc_reference(ch_us: Sequence[float], yaw_ref_prev: float, dt: float,
                 params: ControllerParams) -> Tuple[float, float, float]:
    """(roll, pitch, yaw) reference [rad] from channels 1, 2, 4 (``ch_us`` index 0 = ch 1)."""
    sr, sp, sy = params.rc_sign
    roll = sr * stick(ch_us[RC_ROLL], params) * params.max_angle
    pitch = sp * stick(ch_us[RC_PITCH], params) * params.max_angle
    yaw_stick = stick(ch_us[RC_YAW], params)
    if params.yaw_mode == 'rate':
        yaw = wrap_pi(yaw_ref_prev + sy * yaw_stick * params.yaw_rate_max * dt)
    else:
        yaw = wrap_pi(params.yaw_center + sy * yaw_stick * params.yaw_max_angle)
    return roll, pitch, yaw


# -- mixer ---------------------------------------------------------------------------------

def mix(collective_omega_sq: float, u: Sequence[float], v: VehicleParams) -> np.ndarray:
    """Omega_i^2 [rpm^2] for rotors 1..4 from a collective Omega^2 and u (roll, pitch, yaw) [N].

    Unlimited; see ``limit``. Inverse of ``unmix``.
    """
    diff_rp, diff_y = _differentials(u, v)
    return collective_omega_sq + diff_rp + diff_y


def _differentials(u, v: VehicleParams):
    r = u[0] / v.b                 # Omega4^2 - Omega2^2
    p = u[1] / v.b                 # Omega3^2 - Omega1^2
    y = v.arm * u[2] / v.d         # -Omega1^2 + Omega2^2 - Omega3^2 + Omega4^2
    diff_rp = np.array([-p / 2, -r / 2, p / 2, r / 2])
    diff_y = np.array([-y / 4, y / 4, -y / 4, y / 4])
    return diff_rp, diff_y


def unmix(omega_sq: Sequence[float], v: VehicleParams):
    """(thrust U1 [N], u_roll, u_pitch, u_yaw [N]) produced by rotor speeds Omega_i^2."""
    o1, o2, o3, o4 = (float(x) for x in omega_sq)
    thrust = v.b * (o1 + o2 + o3 + o4)
    return thrust, v.b * (o4 - o2), v.b * (o3 - o1), v.d * (-o1 + o2 - o3 + o4) / v.arm


def limit(collective_omega_sq: float, u: Sequence[float], v: VehicleParams) -> np.ndarray:
    """Mixer with motor limits [idle, max] that preserves attitude authority.

    1. If the differential fits in the motor range, shift the collective to fit it.
    2. Else reduce yaw until it fits; if roll/pitch alone do not fit, scale them down.
    """
    lo = float(v.omega_sq(v.pwm_idle))
    hi = min(float(v.omega_sq(v.pwm_max)), v.rpm_max ** 2)
    avail = hi - lo
    d_rp, d_y = _differentials(u, v)
    d = d_rp + d_y
    if d.max() - d.min() > avail:
        if d_rp.max() - d_rp.min() <= avail:
            # largest k in [0, 1] with span(d_rp + k d_y) <= avail: check each pair
            k = 1.0
            for i in range(4):
                for j in range(4):
                    dy = d_y[i] - d_y[j]
                    if dy > 0.0:
                        k = min(k, (avail - (d_rp[i] - d_rp[j])) / dy)
            d = d_rp + max(k, 0.0) * d_y
        else:
            d = d_rp * (avail / (d_rp.max() - d_rp.min()))
    c = min(max(collective_omega_sq, lo - d.min()), hi - d.max())
    return np.clip(c + d, lo, hi)


def pwm_from_omega_sq(omega_sq, v: VehicleParams) -> tuple:
    """Integer pulses [us], clipped to [pwm_min, pwm_max]."""
    p = np.clip(np.rint(v.pwm(omega_sq)), v.pwm_min, v.pwm_max)
    return tuple(int(x) for x in p)


# -- one control step ----------------------------------------------------------------------

def disarmed_output(v: VehicleParams) -> tuple:
    return (v.pwm_min,) * 4


def step(state: ControllerState, attitude: Sequence[float], rates: Sequence[float],
         reference: Sequence[float], throttle_us: float, dt: float,
         params: ControllerParams, armed: bool = True):
    """One control step. Returns (new state, ControlOutput).

    attitude = (roll, pitch, yaw) estimate [rad]; rates = body (p, q, r) [rad/s] (drift
    corrected); reference = (roll, pitch, yaw) [rad]; throttle_us = collective pulse [us];
    ``armed`` = False (or throttle at/below the cutoff) stops the motors and resets the
    integrators.
    """
    v = params.vehicle
    if not armed or throttle_us <= params.throttle_cutoff_us:
        err = (reference[0] - attitude[0], reference[1] - attitude[1],
               wrap_pi(reference[2] - attitude[2]))
        out = ControlOutput(disarmed_output(v), False, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), err)
        return ControllerState((0.0, 0.0, 0.0), attitude[2], False), out
    us, integ, rc, err = [], [], [], []
    for i, name in enumerate(AXES):
        e = reference[i] - attitude[i]
        if i == 2:
            e = wrap_pi(e)
        u_i, in_i, r_i = axis_step(e, rates[i], state.integral[i], params.gains[name], dt)
        us.append(u_i)
        integ.append(in_i)
        rc.append(r_i)
        err.append(e)
    coll = float(v.omega_sq(throttle_us))
    osq = limit(coll, us, v)
    out = ControlOutput(pwm_from_omega_sq(osq, v), True, tuple(us), tuple(rc), tuple(err))
    return ControllerState(tuple(integ), state.yaw_ref, True), out


def supervised_step(state: ControllerState, decision, rates: Sequence[float],
                    reference_yaw: float, params: ControllerParams):
    """One control step of what quad_attitude.supervisor decided. Returns (new state,
    ControlOutput, reference).

    The reference comes from ``decision.sticks``, or is level with the heading held at
    ``reference_yaw`` (the previous reference's yaw) when there are none; the attitude,
    throttle, arming and dt are the decision's (no attitude: the motors stop)."""
    if decision.sticks is not None:
        ref = rc_reference(decision.sticks, state.yaw_ref, decision.dt, params)
    else:
        ref = (0.0, 0.0, reference_yaw)
    attitude = decision.attitude if decision.attitude is not None else (0.0, 0.0, 0.0)
    state = state._replace(yaw_ref=ref[2])
    state, out = step(state, attitude, rates, ref, decision.throttle_us, decision.dt, params,
                      decision.armed)
    if not out.armed and params.yaw_mode == 'rate':
        state = state._replace(yaw_ref=attitude[2])
    return state, out, ref
