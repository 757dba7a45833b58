"""Supervisor of the attitude controller (pure Python): what to fly, from which attitude.

One `Supervisor.step(t, rc, att_imu, att_vision, controller_armed)` per IMU sample (stamp
``t``) decides, from the latest inputs and their stamps (all times are message stamps):

* **Inputs by stamp.** The RC and vision inputs of the sample stamped t are the newest ones
  stamped *before* t (`StampHistory.before`; vision: more than the node's ``vision_delay``
  before), not the newest that happened to arrive: what a step uses depends on stamps only,
  so a lockstep simulation (which publishes the RC sample of t after the IMU sample of t,
  and guarantees a frame's pose only from t_frame + vision_delay on) gives the same flight
  on every run, whatever the machine's load.

* **Stamps.** dt from the previous sample; a stamp going back, or a gap longer than
  ``max_dt``, gives dt = 0 (the controller's integrators are not advanced).
* **RC.** Lost when the last /rc/in is older than ``rc_timeout``: failsafe, level reference
  with the heading held, throttle limited to ``failsafe_throttle_us``, motors stopped once it
  has lasted ``failsafe_disarm_s`` (or at once if the controller was not armed). Before any
  RC message: disarmed. RC back: control from the sticks again.
* **Attitude source.** ``source`` 'imu' or 'vision', or 'rc': RC channel 5 high
  (quad_common.contract RC_SOURCE >= RC_SWITCH_US) requests vision. Vision is used only while
  its pose is at most ``vision_timeout`` older than the IMU sample (else *stale*) and agrees
  with the IMU attitude: a roll or pitch difference above ``vision_max_disagreement_deg``, or
  above ``vision_sustained_disagreement_deg`` for ``vision_sustained_s``, starts a
  disagreement, which ends once they agree (within the sustained limit) for
  ``vision_agree_s``. Otherwise the IMU attitude is used.
* **Attitude age.** The attitude in use older than its timeout (``vision_timeout`` for
  vision, ``attitude_timeout`` for the IMU), or none yet: motors stopped.

The `Decision` carries the result with named fields; its `events` are the log lines of the
step (see quad_common.events).
"""
import collections
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from quad_common.contract import RC_SOURCE, RC_THROTTLE, switch_high
from quad_common.events import Event, GapLog

IMU, VISION = 0, 1       # = quad_interfaces/ControllerStatus SOURCE_IMU, SOURCE_VISION
SOURCES = ('rc', 'imu', 'vision')
RC_MIN_US, RC_MAX_US = 800, 2200     # pulses outside this are not a receiver reading
RC_STICKS = 4                        # channels 1-4 (roll, pitch, throttle, yaw) are needed


@dataclass(frozen=True)
class SupervisorConfig:
    source: str = 'rc'                  # 'rc' (channel 5), 'imu' or 'vision'
    vision_timeout: float = 0.3         # vision pose older than this is stale [s]
    vision_max_disagreement_deg: float = 15.0        # 0 = no check [deg]
    vision_sustained_disagreement_deg: float = 5.0   # ... for vision_sustained_s [deg]
    vision_sustained_s: float = 0.5     # [s]
    vision_agree_s: float = 0.5         # agreement needed to use vision again [s]
    rc_timeout: float = 0.5             # no RC for this long: failsafe [s]
    attitude_timeout: float = 0.1       # IMU attitude older than this: motors stopped [s]
    failsafe_throttle_us: float = 1300.0  # throttle limit during the failsafe [us]
    failsafe_disarm_s: float = 5.0      # failsafe this long: motors stopped [s]
    max_dt: float = 0.1                 # longer gaps between samples are not integrated [s]
    pwm_min: float = 1000               # throttle when disarmed [us]


class Stamped(NamedTuple):
    t: float                # stamp [s]
    value: Sequence         # channels [us] or (roll, pitch, yaw) [rad]


class Decision(NamedTuple):
    dt: float                       # integration step of the controller [s]
    source_requested: int           # IMU / VISION
    source_active: int
    vision_stale: bool
    rc_failsafe: bool
    armed: bool                     # the controller may run the motors
    attitude: Optional[Tuple[float, float, float]]  # in use (roll, pitch, yaw) [rad]; None
    sticks: Optional[Sequence]      # channels for the reference; None = level, heading held
    throttle_us: float              # collective pulse [us]
    reason: str                     # 'rc', 'failsafe', 'failsafe_disarmed', 'no_rc',
    #                                 'no_attitude'
    events: Tuple[Event, ...] = ()


class StampHistory:
    """The last inputs of one stream, by stamp (integer nanoseconds).

    `before(ns)` is the newest input stamped strictly before ns, whatever came after it, so
    the choice depends on stamps, not on the arrival order of different streams. A stamp at
    or before the newest one replaces the inputs stamped from it on (a time reset, or the
    same stamp sent again)."""

    def __init__(self, size=64):
        self._items = collections.deque(maxlen=size)    # (ns, item), stamps increasing

    def add(self, ns, item):
        while self._items and self._items[-1][0] >= ns:
            self._items.pop()
        self._items.append((ns, item))

    def before(self, ns):
        for stamp, item in reversed(self._items):
            if stamp < ns:
                return item
        return None

    def __len__(self):
        return len(self._items)


def rc_problem(channels):
    """(key, text) if an /rc/in message is not a receiver reading, else None."""
    ch = list(channels)
    if len(ch) < RC_STICKS or any(c == 0 for c in ch[:RC_STICKS]):
        return 'rc:short', f'/rc/in: channels 1-4 missing ({len(ch)} channels); message dropped'
    if any(not RC_MIN_US <= c <= RC_MAX_US for c in ch[:RC_STICKS]):
        return 'rc:range', (f'/rc/in: pulse outside {RC_MIN_US}-{RC_MAX_US} us '
                            f'({ch[:RC_STICKS]}); message dropped')
    return None


class Supervisor:
    """Source selection, vision plausibility, RC failsafe and disarm (see the module doc)."""

    def __init__(self, config: SupervisorConfig = SupervisorConfig(),
                 clock_topic: str = '/imu/data_raw'):
        """`clock_topic`: the topic whose samples step the supervisor (its log messages)."""
        if config.source not in SOURCES:
            raise ValueError(f'source {config.source!r} must be one of {", ".join(SOURCES)}')
        self.cfg = config
        self.clock_topic = clock_topic
        self.max_disagree = math.radians(config.vision_max_disagreement_deg)
        self.sustained = math.radians(config.vision_sustained_disagreement_deg)
        self.last_t = None               # newest sample stamp [s]
        self.gaps = GapLog()
        self.requested = IMU
        self.active = IMU
        self.vision_stale = False
        self.vision_disagrees = False
        self.vision_agree_since = None   # stamp since which vision agrees again
        self.vision_apart_since = None   # stamp since which it is beyond the sustained limit
        self.rc_failsafe = True
        self.rc_was_valid = False
        self.failsafe_since = None       # stamp at which RC was lost
        self._events = []

    def _log(self, level, text, once=None):
        self._events.append(Event(level, text, once))

    def step(self, t, rc: Optional[Stamped], att_imu: Optional[Stamped],
             att_vision: Optional[Stamped], controller_armed: bool) -> Decision:
        """Decision for the IMU sample stamped t; `controller_armed`: the controller ran the
        motors after the previous step."""
        self._events = []
        dt = self._dt(t)
        c = self.cfg
        rc_ok = rc is not None and t - rc.t <= c.rc_timeout
        if rc_ok:
            if self.rc_failsafe and self.rc_was_valid:
                self._log('info', 'RC back: failsafe cleared')
            self.rc_failsafe = False
            self.rc_was_valid = True
            self.failsafe_since = None
        else:
            if not self.rc_failsafe and self.rc_was_valid:
                self._log('warning', f'RC lost (no /rc/in for > {c.rc_timeout} s): failsafe, '
                          f'level attitude, throttle <= {c.failsafe_throttle_us:.0f} us, '
                          f'motors stop after {c.failsafe_disarm_s} s')
            if self.failsafe_since is None:
                self.failsafe_since = t
            self.rc_failsafe = True

        att = self._select_source(t, rc.value if rc_ok else None, att_imu, att_vision)
        limit = c.vision_timeout if self.active == VISION else c.attitude_timeout
        if att is not None and t - att.t > limit:
            att = None
        if att is None:
            self._log('warning', 'no recent attitude estimate: motors stopped', 'att:none')

        if rc_ok:
            sticks, throttle, armed, reason = rc.value, float(rc.value[RC_THROTTLE]), True, 'rc'
        elif self.rc_was_valid and controller_armed and \
                t - self.failsafe_since < c.failsafe_disarm_s:
            sticks, armed, reason = None, True, 'failsafe'
            throttle = min(float(rc.value[RC_THROTTLE]), c.failsafe_throttle_us)
        else:
            sticks, throttle, armed = None, c.pwm_min, False
            reason = 'failsafe_disarmed' if self.rc_was_valid else 'no_rc'
        if att is None:
            armed, reason = False, 'no_attitude'
        return Decision(dt, self.requested, self.active, self.vision_stale, self.rc_failsafe,
                        armed, None if att is None else tuple(att.value), sticks, throttle,
                        reason, tuple(self._events))

    def _dt(self, t):
        c = self.cfg
        dt = 0.0 if self.last_t is None else t - self.last_t
        if dt < 0.0:
            self._log('warning', f'{self.clock_topic}: stamp step {dt:.3f} s outside '
                      f'(0, {c.max_dt}] s; integrators not advanced', 'raw:dt')
            dt = 0.0
        elif dt > c.max_dt:
            if self.gaps.due(t, dt):
                self._log('warning', f'{self.clock_topic}: gap of {dt:.3f} s outside '
                          f'(0, {c.max_dt}] s; integrators not advanced')
            dt = 0.0
        if self.last_t is None or t > self.last_t:
            self.last_t = t
        return dt

    def _select_source(self, t, channels, att_imu, att_vision):
        c = self.cfg
        if c.source == 'imu':
            req = IMU
        elif c.source == 'vision':
            req = VISION
        else:
            req = VISION if channels is not None and switch_high(channels, RC_SOURCE) else IMU
        self.requested = req
        stale = False
        if req == VISION:
            stale = att_vision is None or t - att_vision.t > c.vision_timeout
            if stale and not self.vision_stale:
                age = 'none received' if att_vision is None else \
                    f'age {t - att_vision.t:.3f} s'
                self._log('warning', f'vision pose stale ({age} > {c.vision_timeout} s): '
                          'falling back to the IMU attitude')
            elif not stale and self.vision_stale:
                self._log('info', 'vision pose fresh again: using the vision attitude')
        self.vision_stale = stale
        bad = req == VISION and not stale and self._disagrees(t, att_imu, att_vision)
        self.active = VISION if req == VISION and not stale and not bad else IMU
        return att_vision if self.active == VISION else att_imu

    def _disagrees(self, t, att_imu, att_vision):
        """True while the vision roll/pitch is implausible against the IMU (a diverged filter).

        Without a recent IMU attitude (older than both timeouts) the state is kept."""
        c = self.cfg
        if self.max_disagree <= 0.0 or att_imu is None or \
                t - att_imu.t > max(c.attitude_timeout, c.vision_timeout):
            return self.vision_disagrees
        vis, imu = att_vision.value, att_imu.value
        diff = max(abs(math.remainder(vis[i] - imu[i], 2.0 * math.pi)) for i in (0, 1))
        apart = self.sustained > 0.0 and diff > self.sustained
        if not apart:
            self.vision_apart_since = None
        elif self.vision_apart_since is None:
            self.vision_apart_since = t
        reason = None
        if diff > self.max_disagree:
            reason = f'> {math.degrees(self.max_disagree):.1f}'
        elif apart and t - self.vision_apart_since >= c.vision_sustained_s:
            reason = f'> {math.degrees(self.sustained):.1f} for {c.vision_sustained_s} s'
        if reason is not None:
            self.vision_agree_since = None
            if not self.vision_disagrees:
                self.vision_disagrees = True
                self._log('warning', f'vision attitude disagrees with the IMU by '
                          f'{math.degrees(diff):.1f} deg ({reason}): falling back to the IMU '
                          'attitude')
        elif self.vision_disagrees:
            if apart or diff > self.max_disagree:
                self.vision_agree_since = None
            elif self.vision_agree_since is None:
                self.vision_agree_since = t
            if self.vision_agree_since is not None and \
                    t - self.vision_agree_since >= c.vision_agree_s:
                self.vision_disagrees = False
                self._log('info', 'vision attitude agrees with the IMU again: using the vision '
                          'attitude')
        return self.vision_disagrees
