"""Autopilot boot time -> ROS time, with an offset tracked from the receive times.

Every received message with a boot timestamp t_b (time_boot_ms or time_usec) gives one sample
of the offset  d = t_rx - t_b  = true offset + transport latency (>= 0, jittery). The smallest
sample over a sliding window is the least-delayed one, so the offset estimate is the window
minimum: jitter only ever adds delay, and the window lets the estimate follow the slow drift
between the two clocks (it is re-centred as old minima leave the window).

Reboots: the autopilot's boot time goes backwards (or, after a long outage, the samples jump
far above the estimate). Either resets the window and is reported, so the link can request
its streams again.
"""
import collections
import dataclasses


@dataclasses.dataclass
class TimeSyncConfig:
    window: float = 10.0  # [s] length of the sliding-minimum window (receive time)
    reboot_backstep: float = 0.5  # [s] boot time going back by more than this = reboot
    max_latency: float = 1.0  # [s] samples this far above the estimate are implausible ...
    jump_samples: int = 5  # [-] ... and this many in a row force a reset


class TimeSync:
    """Sliding-window minimum offset tracker (not thread-safe; one caller)."""

    def __init__(self, config=None):
        self.cfg = config or TimeSyncConfig()
        self._win = collections.deque()  # (t_rx, d), d increasing from the front
        self._last_boot = None
        self._high_run = 0
        self.resets = 0  # [count] resets after the first sample (reboots / jumps)

    @property
    def synced(self):
        return bool(self._win)

    @property
    def offset(self):
        """Current offset estimate [s] (ROS time = boot time + offset), None before data."""
        return self._win[0][1] if self._win else None

    def reset(self):
        self._win.clear()
        self._last_boot = None
        self._high_run = 0

    def update(self, boot_time, rx_time):
        """Add one sample (both in seconds); returns True when a reboot/reset was detected."""
        rebooted = False
        if self._last_boot is not None and boot_time < self._last_boot - self.cfg.reboot_backstep:
            rebooted = True
        d = rx_time - boot_time
        if not rebooted and self._win and d > self._win[0][1] + self.cfg.max_latency:
            self._high_run += 1
            if self._high_run >= self.cfg.jump_samples:
                rebooted = True
            else:
                # Implausible sample: keep the estimate, don't add it.
                self._last_boot = boot_time
                return False
        else:
            self._high_run = 0
        if rebooted:
            self.reset()
            self.resets += 1
        self._last_boot = boot_time
        # Monotone deque for the sliding minimum.
        while self._win and self._win[-1][1] >= d:
            self._win.pop()
        self._win.append((rx_time, d))
        while self._win and self._win[0][0] < rx_time - self.cfg.window:
            self._win.popleft()
        return rebooted

    def to_ros(self, boot_time, rx_time=None):
        """Boot time [s] -> ROS time [s]; falls back to rx_time before the first sample."""
        if not self._win:
            return rx_time if rx_time is not None else boot_time
        return boot_time + self._win[0][1]

    def to_boot(self, ros_time):
        """ROS time [s] -> autopilot boot time [s]; None before the first sample."""
        if not self._win:
            return None
        return ros_time - self._win[0][1]
