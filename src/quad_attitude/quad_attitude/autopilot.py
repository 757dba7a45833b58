"""The stable-mode outer loop for an autopilot that holds attitude itself (pure Python).

On a real autopilot (ArduPilot in GUIDED_NOGPS) the inner loops, motors and mixer are the
autopilot's: it takes an attitude target and a thrust (SET_ATTITUDE_TARGET) and holds *its
own* estimate of the attitude at that target. Its estimate comes from its IMU (its EKF never
takes roll and pitch from vision), so a bias of its accelerometer is a bias of the attitude
flown. To fly the *vision* attitude instead, the difference between the two is folded into the
target:

    delta = q_vision^-1 * q_autopilot           (body axes; both at the vision frame's stamp)
    q_target = q_reference * delta

so that when the autopilot holds q_autopilot = q_target, the vision attitude is
q_autopilot * delta^-1 = q_reference. delta is an estimator difference (slowly varying bias),
so it is low-passed (time constant ``correction_tau``); a pair whose difference exceeds
``max_correction_deg`` is not folded in (the supervisor's disagreement rules decide whether
vision is used at all). With the IMU source the target is the reference itself: the
autopilot flies on its own attitude, as in its STABILIZE mode.

Quaternions are w-first, base_link (FLU) in map (ENU), quad_common.rotations.
"""
from collections import deque
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Tuple

import numpy as np
from quad_common import rotations as rot
from quad_common.contract import PWM_MAX_US, PWM_MIN_US, RC_SHUTDOWN, switch_high
from quad_common.events import Event

from . import controller as ctl
from .supervisor import Decision, Supervisor, VISION


@dataclass(frozen=True)
class AutopilotConfig:
    correction_tau: float = 0.5         # low-pass of delta [s]
    max_correction_deg: float = 10.0    # a larger delta is not folded in [deg]
    max_pair_gap: float = 0.05          # autopilot samples this far from the vision stamp
    #                                     are not used for a pair [s]
    stop_on_vision_loss: bool = True    # vision requested but stale / disagreeing: no target


class AttitudeHistory:
    """The autopilot's recent attitudes by stamp, interpolated (slerp) at a given stamp."""

    def __init__(self, size=256):
        self._items = deque(maxlen=size)   # (t [s], q w-first), stamps increasing

    def add(self, t, q):
        while self._items and self._items[-1][0] >= t:
            self._items.pop()
        self._items.append((t, np.asarray(q, dtype=float)))

    def at(self, t, max_gap):
        """Attitude at stamp t, or None when t is not within max_gap of the samples held."""
        items = self._items
        if not items or t > items[-1][0] + max_gap or t < items[0][0] - max_gap:
            return None
        prev = None
        for ti, qi in items:
            if ti >= t:
                if prev is None or ti - t <= 1e-9:
                    return qi if ti - t <= max_gap else None
                tp, qp = prev
                if ti - tp > 2 * max_gap:
                    return None
                return rot.normalize(rot.slerp(qp, qi, (t - tp) / (ti - tp)))
            prev = (ti, qi)
        return items[-1][1]          # t after the newest, within max_gap


class VisionCorrection:
    """delta = q_vision^-1 * q_autopilot, low-passed over the vision frames (module doc)."""

    def __init__(self, config=AutopilotConfig()):
        self.cfg = config
        self.delta = None            # w-first, None until the first pair
        self.t = None
        self.rejected = 0            # pairs beyond max_correction_deg [count]

    def update(self, t, q_vision, q_autopilot):
        """Fold in one pair taken at stamp t [s]. Returns False if the pair was rejected."""
        d = rot.canonical(rot.mul(rot.conj(q_vision), q_autopilot))
        if rot.angle_between(d, rot.IDENTITY) > math.radians(self.cfg.max_correction_deg):
            self.rejected += 1
            return False
        if self.delta is None or self.t is None or t <= self.t:
            self.delta = d
        else:
            a = 1.0 - math.exp(-(t - self.t) / self.cfg.correction_tau)
            self.delta = rot.normalize(rot.slerp(self.delta, d, a))
        self.t = t
        return True

    def reset(self):
        self.delta = None
        self.t = None


def attitude_target(reference_rpy, delta=None):
    """q_target (w-first) for the reference (roll, pitch, yaw) [rad], delta folded in."""
    q = rot.from_euler_rpy(*reference_rpy)
    return rot.canonical(q if delta is None else rot.mul(q, delta))


def thrust_target(throttle_us):
    """SET_ATTITUDE_TARGET thrust in [0, 1] from the throttle stick [us]. ArduPilot reads it
    as a climb rate by default (0.5 = hold the altitude, 0 / 1 = full descent / climb rate)."""
    return min(1.0, max(0.0, (float(throttle_us) - PWM_MIN_US) / (PWM_MAX_US - PWM_MIN_US)))


class Step(NamedTuple):
    """One step of AutopilotLoop: what to send, and why."""
    target: Optional[np.ndarray]    # attitude target (w-first); None = send nothing
    thrust: float                   # [0, 1]
    reference: Tuple[float, float, float]   # (roll, pitch, yaw) [rad]
    error: Tuple[float, float, float]       # reference - attitude in use [rad]
    decision: Decision              # the supervisor's
    held: bool                      # no target: RC ch 6 high, or vision lost (stop_on_...)
    events: Tuple[Event, ...]


class AutopilotLoop:
    """The stable-mode outer loop for an autopilot (module doc), one step per sample of the
    autopilot's own attitude. Inputs are Stamped (t [s], value): RC channels, attitudes
    (roll, pitch, yaw) [rad] of base_link in map. The quad_attitude.supervisor rules decide the
    source and failsafes; controller.rc_reference makes the reference from the sticks.

    No target (`Step.target` None) while RC channel 6 (the vision-computer shutdown) is high,
    or, with `stop_on_vision_loss`, while vision is requested but not in use (stale or
    disagreeing): the link to the autopilot then falls back (bridge_node
    setpoint_fallback_mode)."""

    def __init__(self, sup_config, params, config=AutopilotConfig()):
        self.sup = Supervisor(sup_config, clock_topic='/mavlink/attitude')
        self.params, self.cfg = params, config
        self.history = AttitudeHistory()
        self.correction = VisionCorrection(config)
        self.rc = self.vision = self.autopilot = None       # Stamped
        self.yaw_ref = None
        self.shutdown = self.lost = False

    def on_vision(self, vision):
        """A vision attitude: paired with the autopilot's at its stamp and folded in.
        Returns an Event when the pair was too far apart to be folded in, else None."""
        self.vision = vision
        q_ap = self.history.at(vision.t, self.cfg.max_pair_gap)
        if q_ap is None or self.correction.update(vision.t, rot.from_euler_rpy(*vision.value),
                                                  q_ap):
            return None
        return Event('warning', f'vision and autopilot attitude differ by more than '
                     f'{self.cfg.max_correction_deg} deg; not folded into the target',
                     once='pose:far')

    def step(self, autopilot):
        """One step for the autopilot attitude `autopilot` (Stamped)."""
        self.autopilot = autopilot
        self.history.add(autopilot.t, rot.from_euler_rpy(*autopilot.value))
        d = self.sup.step(autopilot.t, self.rc, autopilot, self.vision, True)
        events = list(d.events)
        shutdown = self.rc is not None and switch_high(self.rc.value, RC_SHUTDOWN)
        if shutdown != self.shutdown:
            self.shutdown = shutdown
            events.append(Event('warning', 'RC channel 6 high (vision computer shutdown): no '
                                'attitude targets until it is low again') if shutdown else
                          Event('info', 'RC channel 6 low: attitude targets again'))
        lost = (self.cfg.stop_on_vision_loss and d.source_requested == VISION
                and d.source_active != VISION)
        if lost != self.lost:
            self.lost = lost
            events.append(Event('warning', 'vision lost or disagreeing: no attitude targets '
                                '(the autopilot falls back) until it is good again') if lost
                          else Event('info', 'vision good again: attitude targets again'))
        if self.yaw_ref is None:
            self.yaw_ref = autopilot.value[2]
        if d.sticks is not None:
            ref = ctl.rc_reference(d.sticks, self.yaw_ref, d.dt, self.params)
        else:
            ref = (0.0, 0.0, self.yaw_ref)
        self.yaw_ref = ref[2]
        vision = d.source_active == VISION and self.correction.delta is not None
        held = shutdown or lost
        target = None if held else attitude_target(ref, self.correction.delta if vision
                                                   else None)
        used = d.attitude if d.attitude is not None else autopilot.value
        error = tuple(ctl.wrap_pi(r - a) for r, a in zip(ref, used))
        thrust = thrust_target(d.throttle_us) if d.armed else 0.0
        return Step(target, thrust, ref, error, d, held, tuple(events))
