"""Which raw IMU samples the controller steps, and when (pure Python): controller_node's
pairing of each /imu/data_raw sample with the DCM estimate of the same stamp.

`ImuSync(timeout, attitude_timeout)`, fed with stamps (ns and s) and wall times:

* `on_raw(ns, t, key, gyro, accel, sample, now)` -> (`STEP`, the samples to step now, in
  order), (`WAIT`, []) when the sample waits for its estimate, (`REPEAT`, []) for the sample
  stepped last sent again (answer it with the same command), (`IGNORE`, []) for one already
  waiting, (`BAD`, the problem) for a gyro sample that cannot be stepped (answer it with the
  last command). `key` identifies the stamp in both streams (e.g. (sec, nanosec)).
  A sample waits for the estimate of its stamp only while the estimates are in step: there is
  one, not older than `attitude_timeout`, no timeout since the last one, and the DCM will take
  this sample (its accelerometer is usable); otherwise the waiting samples and this one are
  stepped at once.
* `on_estimate(key, t, att, rate)` -> the waiting samples stamped up to t, now stepped with it.
* `on_timer(now)` -> the waiting samples, when the oldest has waited `timeout` (wall): the
  estimates are then not waited for until one comes again (a stopped DCM costs one timeout).
* `bias`: the DCM's gyro bias, the raw gyro minus the estimate's rate of the same stamp,
  whichever of the two came first, so a step's bias does not depend on arrival order.

`sample` is the caller's (its message); the caller reports each step with `stepped(ns)`.
"""
import collections
import math

from . import dcm
from .supervisor import Stamped

STEP, WAIT, REPEAT, IGNORE, BAD = 'step', 'wait', 'repeat', 'ignore', 'bad'
RAW_KEPT = 64       # raw gyro samples kept for the bias pairing


class ImuSync:

    def __init__(self, timeout, attitude_timeout):
        self.timeout = timeout      # wall time a sample waits at most [s] (0: no wait)
        self.attitude_timeout = attitude_timeout    # an estimate older: no wait [s]
        self.att = None             # Stamped: the latest estimate's attitude
        self.bias = (0.0, 0.0, 0.0)     # gyro bias from the DCM [rad/s]
        self.lost = False           # an estimate did not come in time: no wait until one does
        self.last_ns = None         # the sample stepped last
        self._raw = {}              # stamp key -> raw gyro, for the bias
        self._rate = None           # (stamp key, rate) of the latest estimate
        self._pending = collections.deque()     # (wall time, ns, t, sample)

    @property
    def waiting(self):
        return bool(self._pending)

    def stepped(self, ns):
        """The caller stepped the sample stamped ns."""
        self.last_ns = ns

    def on_raw(self, ns, t, key, gyro, accel, sample, now):
        if ns == self.last_ns:
            return REPEAT, []
        if any(p[1] == ns for p in self._pending):
            return IGNORE, []
        problem = dcm.sample_problem(gyro, None, None)
        if problem:
            return BAD, problem
        self._raw[key] = tuple(gyro)
        if len(self._raw) > RAW_KEPT:
            self._raw.pop(next(iter(self._raw)))
        self._update_bias(key)      # the estimate of this stamp may have come first
        att = self.att
        if (self.timeout > 0.0 and not self.lost and att is not None
                and att.t < t <= att.t + self.attitude_timeout
                and not dcm.sample_problem(None, accel)):
            self._pending.append((now, ns, t, sample))
            return WAIT, []
        return STEP, self._release() + [sample]

    def on_estimate(self, key, t, att, rate):
        self.att = Stamped(t, att)
        self._rate = (key, tuple(rate))
        self._update_bias(key)
        self.lost = False
        out = []
        while self._pending and self._pending[0][2] <= t:
            out.append(self._pending.popleft()[3])
        return out

    def on_timer(self, now):
        """(timed out, the samples released)."""
        if self._pending and self._pending[0][0] <= now - self.timeout:
            self.lost = True
            return True, self._release()
        return False, []

    def _release(self):
        out = [p[3] for p in self._pending]
        self._pending.clear()
        return out

    def _update_bias(self, key):
        raw = self._raw.get(key)
        if raw is not None and self._rate is not None and self._rate[0] == key \
                and all(math.isfinite(x) for x in self._rate[1]):
            self.bias = tuple(r - c for r, c in zip(raw, self._rate[1]))
