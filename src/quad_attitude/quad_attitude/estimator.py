"""The DCM estimator with its life cycle (pure Python): what dcm_node runs on its samples.

`DcmEstimator(config)` is fed samples with their stamps, `on_mag(t, mag)` and
`on_imu(t, gyro, accel) -> DcmState or None` (None: no estimate for this sample), and owns:

* **Input checks.** Non-finite or absurd samples (quad_attitude.dcm.sample_problem, with
  the configured limits) and a zero magnetic field are dropped; so are IMU samples without a
  gyro (REP-145: angular_velocity_covariance[0] = -1, e.g. an accelerometer-only dataset):
  the filter integrates the gyro, and zeros in its place would give a wrong attitude.
* **Start-up.** The attitude is initialised from the mean of the first ``init_average``
  seconds (stamps) of accelerometer and magnetometer samples (tilt and heading), or from the
  accelerometer alone (yaw = 0) if no magnetometer sample came within ``init_mag_wait``.
* **Stamps.** A repeated or backwards stamp is dropped; one more than ``reset_jump`` back is
  a time reset (a restarted bag or simulator): the estimate starts again. A gap longer than
  ``max_dt`` is not integrated: the estimate is given again for the first sample after it
  and resumes (the drift correction pulls it back).
* **Magnetometer by stamp.** Each IMU sample takes the newest magnetometer sample stamped
  strictly before it and at most ``mag_timeout`` older (dcm.sample_before), whatever the
  arrival order, so a replay gives the same yaw on any machine.
* **A disturbed magnetometer** (robust mode: its trust, dcm.mag_trust, below 1/2) is named
  once per episode, its end (trust back above 0.9) too, and a reference learned again.

Log lines are returned as quad_common.events.Event (`take_events`); `dropped` counts the
samples dropped per reason.
"""
import collections
from dataclasses import dataclass, field
import math

from quad_common import rotations
from quad_common.events import Event, GapLog

from . import dcm

MAG_HISTORY = 50        # magnetometer samples kept for the choice by stamp (0.5 s at 100 Hz)
MAG_LOW, MAG_OK = 0.5, 0.9   # magnetometer trust that starts / ends a disturbance episode


@dataclass(frozen=True)
class EstimatorConfig:
    params: dcm.DcmParams = field(default_factory=dcm.DcmParams)
    max_dt: float = 0.1             # longer stamp gaps are not integrated [s]
    mag_timeout: float = 0.5        # magnetometer samples older than this are not used [s]
    init_average: float = 0.25      # samples averaged for the initial attitude [s]
    init_mag_wait: float = 1.0      # wait for a magnetometer sample before yaw = 0 [s]
    reset_jump: float = 1.0         # a stamp this far back re-initialises [s]
    gyro_limit: float = dcm.GYRO_LIMIT     # [rad/s]
    accel_limit: float = dcm.ACCEL_LIMIT   # [m/s^2]
    mag_limit: float = dcm.MAG_LIMIT       # [T]


class DcmEstimator:
    """dcm.DcmFilter driven by stamped samples, with start-up, resets, gaps (see module doc)."""

    def __init__(self, config: EstimatorConfig = EstimatorConfig()):
        self.cfg = config
        self.limits = dict(gyro_limit=config.gyro_limit, accel_limit=config.accel_limit,
                           mag_limit=config.mag_limit)
        self.state = None           # dcm.DcmState once initialised
        self._filter = None         # dcm.DcmFilter from the initial state on
        self.last_t = None          # stamp of the last sample used [s]
        self.first_t = None         # stamp of the first start-up sample [s]
        self._init_last = None      # stamp of the newest start-up sample [s]
        self._init_acc, self._init_mag = [], {}
        self.mags = collections.deque(maxlen=MAG_HISTORY)   # (t, (x, y, z))
        self.gaps = GapLog()
        self.dropped = collections.Counter()    # reason -> samples dropped
        self.resets = 0
        self._events = []
        self._mag_low = False       # in a disturbed-magnetometer episode
        self._mag_n = 0.0           # samples of the field reference after the last sample

    def take_events(self):
        """The log events since the last call."""
        ev, self._events = self._events, []
        return ev

    def _drop(self, key, text):
        self.dropped[key] += 1
        self._events.append(Event('warning', text, key))

    def on_mag(self, t, mag) -> bool:
        """A magnetometer sample [T, body]; False if it was dropped."""
        m = tuple(mag)
        problem = dcm.sample_problem(None, None, m, **self.limits)
        if problem is None and math.sqrt(sum(c * c for c in m)) <= 0.0:
            problem = 'zero mag'
        if problem:
            self._drop('mag:' + problem, f'/imu/mag: {problem}; sample dropped')
            return False
        self.mags.append((t, m))
        return True

    def on_imu(self, t, gyro, accel, gyro_known=True):
        """An IMU sample (gyro [rad/s], accel [m/s^2], body): the estimate for it, or None.

        gyro_known False (the sample has no gyro): refused, with one warning."""
        if not gyro_known:
            self._drop('imu:no gyro', '/imu/data_raw: no gyro in the samples '
                       '(angular_velocity_covariance[0] = -1): refused, no /imu/data is '
                       'published for them')
            return None
        problem = dcm.sample_problem(gyro, accel, None, **self.limits)
        if problem:
            self._drop('imu:' + problem, f'/imu/data_raw: {problem}; sample dropped')
            return None
        mag_sample = dcm.sample_before(self.mags, t, self.cfg.mag_timeout)
        if self.state is None:
            return self._initialise(t, accel, mag_sample)
        dt = t - self.last_t
        if dt <= 0.0:
            if dt < -self.cfg.reset_jump:
                self._events.append(Event('warning', f'/imu/data_raw stamp jumped back '
                                          f'{-dt:.3f} s: time reset, re-initialising the '
                                          'attitude'))
                self.resets += 1
                self.state = None
                self._mag_low, self._mag_n = False, 0.0
                self.first_t = None
                return self._initialise(t, accel, mag_sample)
            kind = 'repeated' if dt == 0.0 else 'backwards'
            self._drop('imu:' + kind, f'/imu/data_raw: {kind} stamp ({dt * 1e3:.3f} ms); '
                       'sample dropped')
            return None
        self.last_t = t
        if dt > self.cfg.max_dt:
            if self.gaps.due(t, dt):
                self._events.append(Event('warning', f'/imu/data_raw: gap of {dt:.3f} s > '
                                          f'max_dt {self.cfg.max_dt:.3f} s not integrated; '
                                          'estimate resumes'))
            return self.state
        mag = mag_sample[1] if mag_sample else None
        self._filter.update(gyro, accel, mag, dt)
        self.state = self._filter.state
        if mag is not None:
            self._watch_mag(mag)
        return self.state

    def _watch_mag(self, mag):
        p, st = self.cfg.params, self.state
        n = st.mag.n
        if n < self._mag_n:
            self._events.append(Event('warning', '/imu/mag: the field stayed different from '
                                      f'its reference for {dcm.MAG_RECOVER_S:.0f} s: '
                                      'reference learned again from it'))
            self._mag_low = False
        self._mag_n = n
        w = dcm.mag_trust(st, p)
        if w < MAG_LOW and not self._mag_low:
            self._mag_low = True
            mn = math.sqrt(sum(c * c for c in mag))       # this sample against the reference
            dn = mn * n / st.mag.sum_norm - 1.0
            up = st.r[6], st.r[7], st.r[8]      # the world's up axis in body
            du = sum(u * c for u, c in zip(up, mag)) / mn - st.mag.sum_up / n
            self._events.append(Event('warning', '/imu/mag: field differs from its start-up '
                                      f'reference (magnitude {dn * 100:+.1f} %, vertical '
                                      f'component {du:+.3f}): magnetometer distrusted, yaw '
                                      'held on the gyro'))
        elif w > MAG_OK and self._mag_low:
            self._mag_low = False
            self._events.append(Event('info', '/imu/mag: field agrees with its reference '
                                      'again: magnetometer trusted'))

    def _initialise(self, t, accel, mag_sample):
        p = self.cfg.params
        if self.first_t is None:
            self.first_t = t
            self._init_acc, self._init_mag = [], {}
        elif t <= self._init_last:
            # a sample sent again (lockstep re-sends unanswered ones) or out of order: once
            if self._init_last - t > self.cfg.reset_jump:
                self.first_t, self._init_acc, self._init_mag = t, [], {}   # time reset
            else:
                return None
        self._init_last = t
        # Average the first init_average seconds of samples: one noisy sample would start
        # the estimate a degree or more off in tilt and heading.
        self._init_acc.append(tuple(accel))
        if mag_sample is not None:
            self._init_mag[mag_sample[0]] = mag_sample[1]
        if t - self.first_t < self.cfg.init_average:
            return None
        if not self._init_mag and p.use_mag and t - self.first_t < self.cfg.init_mag_wait:
            return None      # wait a little for a magnetometer sample
        acc = [sum(c) / len(self._init_acc) for c in zip(*self._init_acc)]
        mags = list(self._init_mag.values())
        mag = [sum(c) / len(mags) for c in zip(*mags)] if mags else None
        try:
            self.state = dcm.initial_state(acc, mag if p.use_mag else None, p)
            self._filter = dcm.DcmFilter(self.state, p)
        except ValueError as exc:
            self._events.append(Event('warning', f'cannot initialise from /imu/data_raw: {exc}',
                                      'imu:init'))
            return None
        if mag is None and p.use_mag:
            self._events.append(Event('warning', 'no /imu/mag sample: initialised with yaw = 0'))
        r, pi, y = (math.degrees(a) for a in rotations.rotation_to_euler(dcm.matrix(self.state)))
        self._events.append(Event('info', f'attitude initialised: roll {r:.1f} pitch {pi:.1f} '
                                  f'yaw {y:.1f} deg'))
        self.last_t = t
        return self.state
