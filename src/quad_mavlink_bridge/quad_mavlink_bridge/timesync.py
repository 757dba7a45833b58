"""Autopilot boot time -> ROS time, with an offset tracked from the receive times.

Every received message with a boot timestamp t_b (time_boot_ms or time_usec) gives one sample
of the offset  d = t_rx - t_b  = true offset + transport latency (>= 0, jittery). The smallest
sample over a sliding window is the least-delayed one, so the offset estimate is the window
minimum: jitter only ever adds delay, and the window lets the estimate follow the slow drift
between the two clocks (it is re-centred as old minima leave the window).

Two different events, never confused:

- **Reboot** (`REBOOT`): the boot time really goes back, i.e. `reboot_samples` consecutive
  samples are more than `reboot_backstep` below the newest boot time seen. (A single stale
  or reordered sample is not enough; it is neither used nor counted.) The window restarts on
  the new clock, and the link requests its streams again.
- **Clock step** (`STEP`): the boot time keeps going forward but the samples sit far above
  the estimate (d > estimate + `max_latency`) for at least `step_samples` samples *and*
  `step_confirm` seconds of receive time. A loaded autopilot (SITL on a busy machine) whose
  clock stalls and then catches up produces exactly this: first a run of late samples, then a
  burst whose boot times advance faster than real time. A burst is over well within
  `step_confirm`, so it changes nothing (the late samples are stamped on the old estimate,
  the catching-up ones pull the minimum back down); only a clock that stays behind is
  re-anchored. It is not a reboot: not counted as one, no streams re-requested.

After a reconnect or a heartbeat timeout the link calls `restart()`: the offset is learnt
afresh from the next sample, the newest boot time is kept for the reboot test.
"""
import collections
import dataclasses

REBOOT = 'reboot'
STEP = 'step'


@dataclasses.dataclass
class TimeSyncConfig:
    window: float = 10.0  # [s] length of the sliding-minimum window (receive time)
    reboot_backstep: float = 0.5  # [s] boot time this far below the newest one ...
    reboot_samples: int = 2  # [-] ... on this many samples in a row = reboot
    max_latency: float = 1.0  # [s] samples this far above the estimate are implausible ...
    step_samples: int = 5  # [-] ... and this many in a row ...
    step_confirm: float = 1.0  # [s] ... spanning this much receive time re-anchor (STEP)


class TimeSync:
    """Sliding-window minimum offset tracker (not thread-safe; one caller)."""

    def __init__(self, config=None):
        self.cfg = config or TimeSyncConfig()
        self._win = collections.deque()  # (t_rx, d), d increasing from the front
        self._last_boot = None  # newest boot time accepted on the current clock [s]
        self._back_run = 0
        self._high_run = 0
        self._high_since = None  # receive time of the first sample of the high run
        self.reboots = 0  # [count] REBOOT events
        self.steps = 0  # [count] STEP events
        self.last_step = 0.0  # [s] size of the last step (new offset - old offset)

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
        self._back_run = 0
        self._high_run = 0
        self._high_since = None

    def restart(self):
        """Forget the offset but not the newest boot time: after a reconnect or a heartbeat
        timeout the next samples re-anchor at once (a restarted autopilot's clock has an
        unrelated offset), and a boot time that went back is still seen as a reboot."""
        last = self._last_boot
        self.reset()
        self._last_boot = last

    def _went_back(self, boot_time):
        return self._last_boot is not None and \
            boot_time < self._last_boot - self.cfg.reboot_backstep

    def update(self, boot_time, rx_time):
        """Add one sample (both in seconds); returns REBOOT, STEP or None."""
        event = None
        if self._went_back(boot_time):
            self._back_run += 1
            if self._back_run < self.cfg.reboot_samples:
                return None  # not (yet) evidence of a reboot: neither used nor counted
            self.reset()
            self.reboots += 1
            event = REBOOT
        else:
            self._back_run = 0
        d = rx_time - boot_time
        if event is None and self._win and d > self._win[0][1] + self.cfg.max_latency:
            self._high_run += 1
            if self._high_since is None:
                self._high_since = rx_time
            if (self._high_run < self.cfg.step_samples
                    or rx_time - self._high_since < self.cfg.step_confirm):
                # Late sample (queued, or a stalled clock): keep the estimate, don't add it.
                self._last_boot = max(self._last_boot, boot_time)
                return None
            self.last_step = d - self._win[0][1]
            self._win.clear()
            self.steps += 1
            event = STEP
        self._high_run = 0
        self._high_since = None
        if self._last_boot is None or boot_time > self._last_boot:
            self._last_boot = boot_time
        # Monotone deque for the sliding minimum.
        while self._win and self._win[-1][1] >= d:
            self._win.pop()
        self._win.append((rx_time, d))
        while self._win and self._win[0][0] < rx_time - self.cfg.window:
            self._win.popleft()
        return event

    def to_ros(self, boot_time, rx_time=None):
        """Boot time [s] -> ROS time [s]; the receive time before the first sample, and for a
        sample far behind the current clock (a possible reboot not yet confirmed)."""
        if not self._win or (rx_time is not None and self._went_back(boot_time)):
            return rx_time if rx_time is not None else boot_time
        return boot_time + self._win[0][1]

    def to_boot(self, ros_time):
        """ROS time [s] -> autopilot boot time [s]; None before the first sample."""
        if not self._win:
            return None
        return ros_time - self._win[0][1]
