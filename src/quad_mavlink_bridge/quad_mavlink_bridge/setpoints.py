"""What bridge_node's setpoint timer sends to the autopilot (pure Python, no ROS or MAVLink).

`SetpointGate(timeout, mode, fallback_mode)` holds the newest RC override, attitude target and
thrust with their receive times (`set_rc_override`, `set_attitude_target`, `set_thrust`) and
decides, at each `tick(now, connected, request_mode)`:

* RC override: sent while connected and fresh (received within `timeout`); once it stops (a
  stale source, the link lost) it is released once (all channels 0: back to the radio).
* Attitude target + thrust: sent while connected and both fresh. When they stop, the autopilot
  is asked for `fallback_mode` (if one is set and the link is up); when they come again, for
  `mode` again (only if the fallback was taken).

`request_mode(name) -> bool` is the caller's (a DO_SET_MODE it could send); the returned
`Tick` says what to send and what to log.
"""
from dataclasses import dataclass, field
from typing import Optional

from quad_common.events import Event


@dataclass
class Tick:
    rc_override: Optional[object] = None    # the RC override message to send
    rc_release: Optional[str] = None        # why the RC override is released now
    target: Optional[tuple] = None          # (attitude target message, thrust 0..1) to send
    events: list = field(default_factory=list)


class SetpointGate:

    def __init__(self, timeout, mode, fallback_mode=''):
        self.timeout = timeout              # setpoints older than this are not sent [s]
        self.mode = mode.upper()            # the autopilot mode of the attitude targets
        self.fallback = fallback_mode.upper()   # asked for when the targets stop ('' = none)
        self._rc = self._target = self._thrust = None   # (value, receive time)
        self.rc_active = False          # RC override was being sent
        self.targets_active = False     # attitude targets were being sent
        self.fell_back = False          # the fallback mode was requested for stopped targets

    def set_rc_override(self, msg, now):
        self._rc = (msg, now)

    def set_attitude_target(self, msg, now):
        self._target = (msg, now)

    def set_thrust(self, value, now):
        self._thrust = (float(value), now)

    def _fresh(self, item, now):
        return item is not None and now - item[1] <= self.timeout

    def release(self, why):
        """The RC override stops (why, to log and send the release) or was not active (None)."""
        if not self.rc_active:
            return None
        self.rc_active = False
        return why

    def tick(self, now, connected, request_mode, rc_enabled=True, targets_enabled=True):
        out = Tick()
        if rc_enabled:
            if connected and self._fresh(self._rc, now):
                out.rc_override = self._rc[0]
                self.rc_active = True
            else:
                out.rc_release = self.release('stale source' if connected else 'link lost')
        if not targets_enabled:
            return out
        fresh = connected and self._fresh(self._target, now) and self._fresh(self._thrust, now)
        if not fresh and self.targets_active:
            self.targets_active = False
            if self.fallback and connected:
                self.fell_back = request_mode(self.fallback)
                out.events.append(Event('warning', 'attitude targets stopped: autopilot to '
                                        f'{self.fallback}'))
        if fresh:
            if self.fell_back and request_mode(self.mode):
                self.fell_back = False
                out.events.append(Event('info', f'attitude targets again: autopilot to '
                                        f'{self.mode}'))
            self.targets_active = True
            out.target = (self._target[0], min(1.0, max(0.0, self._thrust[0])))
        return out
