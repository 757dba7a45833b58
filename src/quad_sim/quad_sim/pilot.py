"""Scripted pilot (RC stick references) and scripted hand (attitude trajectory on the rig).

Scenario file (YAML)::

    duration: 20.0                 # suggested simulated duration [s] (sim_node may override)
    rc:
      defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1000, 6: 1000}   # [us]
      segments:                    # applied in order; a later active segment wins
        - {ch: 3, type: ramp, t0: 1.0, t1: 3.0, from: 1000, to: 1395}   # holds 'to' after t1
        - {ch: 4, type: step, t0: 5.0, value: 1600, until: 8.0}
        - {ch: 2, type: sine, t0: 2.0, until: 12.0, offset: 1500, amplitude: 50, period: 4.0}
        - {ch: 1, type: hold, t0: 0.0, until: 3.0, value: 1500}
    hand:                          # optional: kinematic attitude override
      t0: 1.0                      # start [s]; the motion fades in over `fade` [s]
      until: 25.0                  # end [s]; attitude then stays where it is, rates zero
      fade: 1.0
      roll:  [{amplitude_deg: 8, freq_hz: 0.23, phase_deg: 0}, ...]
      pitch: [...]
      yaw:   [...]                 # sinusoids, plus optional yaw_rate_deg_s (a sweep)
      yaw_rate_deg_s: 10.0

Channel values outside every active segment take the default. Every segment is active on
[t0, until) (until defaults to the end of time).
"""
import math
import pathlib

from quad_common import contract as rc
from quad_common.rotations import euler_rates_to_body, from_euler_rpy
import yaml

N_CHANNELS = rc.RC_CHANNELS
# channel number (1-based, as in scenario files) -> pulse width [us]: sticks centred, throttle
# low, both switches low (attitude source IMU, no shutdown request)
DEFAULT_RC = {rc.RC_ROLL + 1: rc.RC_CENTER_US, rc.RC_PITCH + 1: rc.RC_CENTER_US,
              rc.RC_THROTTLE + 1: float(rc.PWM_MIN_US), rc.RC_YAW + 1: rc.RC_CENTER_US,
              rc.RC_SOURCE + 1: float(rc.PWM_MIN_US), rc.RC_SHUTDOWN + 1: float(rc.PWM_MIN_US)}
_TYPES = ('step', 'hold', 'ramp', 'sine')


class Segment:
    def __init__(self, spec):
        self.ch = int(spec['ch'])
        if not 1 <= self.ch <= N_CHANNELS:
            raise ValueError(f'segment channel {self.ch} outside 1..{N_CHANNELS}')
        self.type = spec['type']
        if self.type not in _TYPES:
            raise ValueError(f'segment type {self.type!r} not in {_TYPES}')
        self.t0 = float(spec.get('t0', 0.0))
        self.until = float(spec.get('until', math.inf))
        if self.type in ('step', 'hold'):
            self.value = float(spec['value'])
        elif self.type == 'ramp':
            self.t1 = float(spec['t1'])
            if self.t1 <= self.t0:
                raise ValueError('ramp needs t1 > t0')
            self.v0, self.v1 = float(spec['from']), float(spec['to'])
        else:
            self.offset = float(spec.get('offset', rc.RC_CENTER_US))
            self.amp = float(spec['amplitude'])
            self.period = float(spec['period'])
            self.phase = math.radians(float(spec.get('phase_deg', 0.0)))

    def active(self, t):
        return self.t0 <= t < self.until

    def value_at(self, t):
        if self.type in ('step', 'hold'):
            return self.value
        if self.type == 'ramp':
            a = min(1.0, (t - self.t0) / (self.t1 - self.t0))
            return self.v0 + a * (self.v1 - self.v0)
        return self.offset + self.amp * math.sin(2 * math.pi * (t - self.t0) / self.period
                                                 + self.phase)


class RcScript:
    """RC channel pulse widths [us] as a function of simulated time [s]."""

    def __init__(self, spec=None):
        spec = spec or {}
        self.defaults = dict(DEFAULT_RC)
        for k, v in (spec.get('defaults') or {}).items():
            ch = int(str(k).lstrip('ch'))
            if not 1 <= ch <= N_CHANNELS:
                raise ValueError(f'default for channel {ch} outside 1..{N_CHANNELS}')
            self.defaults[ch] = float(v)
        self.segments = [Segment(s) for s in (spec.get('segments') or [])]

    def channels(self, t):
        """Six pulse widths [us] (ints, clamped to 800..2200) at time t."""
        vals = dict(self.defaults)
        for s in self.segments:
            if s.active(t):
                vals[s.ch] = s.value_at(t)
        return [int(round(min(2200.0, max(800.0, vals[c])))) for c in range(1, N_CHANNELS + 1)]


def _smoothstep(x):
    """Smooth 0 -> 1 on [0, 1] with zero slope at both ends, and its derivative."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    return x * x * (3 - 2 * x), 6 * x * (1 - x)


class HandScript:
    """Prescribed attitude (ZYX Euler) on the rig: sums of sinusoids plus a yaw sweep."""

    def __init__(self, spec, limit_deg=20.0):
        self.t0 = float(spec.get('t0', 0.0))
        self.until = float(spec.get('until', math.inf))
        self.fade = max(1e-6, float(spec.get('fade', 1.0)))
        self.yaw_rate = math.radians(float(spec.get('yaw_rate_deg_s', 0.0)))
        self.terms = {}
        for axis in ('roll', 'pitch', 'yaw'):
            self.terms[axis] = [(math.radians(float(s['amplitude_deg'])),
                                 2 * math.pi * float(s['freq_hz']),
                                 math.radians(float(s.get('phase_deg', 0.0))))
                                for s in (spec.get(axis) or [])]
        for axis in ('roll', 'pitch'):
            # each term is A (sin(w t + ph) - sin(ph)), bounded by A (1 + |sin ph|)
            total = sum(abs(a) * (1 + abs(math.sin(ph))) for a, _, ph in self.terms[axis])
            if math.degrees(total) > limit_deg + 1e-9:
                raise ValueError(f'hand {axis} excursion can reach {math.degrees(total):.1f} '
                                 f'deg, beyond the rig limit {limit_deg:.1f} deg')
        self.yaw0 = 0.0

    def active(self, t):
        return t >= self.t0

    def _axis(self, axis, tau, env, denv):
        val = dval = 0.0
        for a, w, ph in self.terms[axis]:
            # sin(w tau + ph) - sin(ph): starts at zero so the fade-in has nothing to jump.
            s = math.sin(w * tau + ph) - math.sin(ph)
            val += a * s
            dval += a * w * math.cos(w * tau + ph)
        return env * val, denv * val + env * dval

    def attitude(self, t):
        """(q w x y z, body rate [rad/s], (roll, pitch, yaw) [rad]) at time t."""
        tau = max(0.0, min(t, self.until) - self.t0)
        env, denv = _smoothstep(tau / self.fade)
        denv /= self.fade
        r, dr = self._axis('roll', tau, env, denv)
        p, dp = self._axis('pitch', tau, env, denv)
        y, dy = self._axis('yaw', tau, env, denv)
        # Yaw sweep: the rate fades in with the same envelope (integral of env * rate).
        if self.yaw_rate:
            x = min(tau / self.fade, 1.0)
            ramp_int = self.fade * (x ** 3 - 0.5 * x ** 4) if x < 1.0 else self.fade * 0.5
            y += self.yaw_rate * (ramp_int + max(0.0, tau - self.fade))
            dy += self.yaw_rate * env
        y += self.yaw0
        if t >= self.until:
            dr = dp = dy = 0.0
        w = euler_rates_to_body(r, p, dr, dp, dy)
        return from_euler_rpy(r, p, y), w, (r, p, y)


class Scenario:
    def __init__(self, spec=None, limit_deg=20.0):
        spec = spec or {}
        self.duration = float(spec.get('duration', 0.0))   # 0 = not given
        self.rc = RcScript(spec.get('rc'))
        self.hand = HandScript(spec['hand'], limit_deg) if spec.get('hand') else None


def load_scenario(path, limit_deg=20.0):
    """Scenario from a YAML file; empty path -> sticks centred, throttle low, no hand."""
    if not path:
        return Scenario(None, limit_deg)
    data = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    return Scenario(data, limit_deg)
