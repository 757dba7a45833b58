"""dcm_node: /imu/data_raw + /imu/mag -> /imu/data (DCM attitude, REP-145).

dt comes from consecutive message stamps. Every /imu/data_raw sample that is used produces one
/imu/data message with the same header. Bad samples (non-finite, absurd magnitude, repeated or
backwards stamps) are dropped with one warning per kind; gaps longer than ``max_dt`` are not
integrated (the estimate resumes from the last state; the drift correction pulls it back).
The attitude is initialised from the mean of the first ``init_average`` seconds of valid
accelerometer + magnetometer samples (tilt and heading), or from the accelerometer alone
(yaw = 0) if no magnetometer sample arrived within ``init_mag_wait`` seconds of stamp time.
"""
import collections
import math
import sys

from quad_attitude import conversions as cv
from quad_attitude import dcm
from quad_attitude import startup
from quad_attitude.startup import describe as _desc, GAP_LOG_PERIOD
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, MagneticField


class DcmNode(Node):

    def __init__(self):
        super().__init__('dcm_node')
        dp = dcm.DcmParams()
        f = self.declare_parameter
        p = dict(
            kp_rp=f('kp_rp', dp.kp_rp, _desc('roll/pitch P gain [rad/s per rad]', 0.0, 100.0)),
            ki_rp=f('ki_rp', dp.ki_rp, _desc('roll/pitch I gain [rad/s^2 per rad]', 0.0, 100.0)),
            kp_yaw=f('kp_yaw', dp.kp_yaw, _desc('yaw P gain [rad/s per rad]', 0.0, 100.0)),
            ki_yaw=f('ki_yaw', dp.ki_yaw, _desc('yaw I gain [rad/s^2 per rad]', 0.0, 100.0)),
            accel_lpf_tau=f('accel_lpf_tau', dp.accel_lpf_tau,
                            _desc('accelerometer low-pass time constant [s], 0 = off', 0.0, 10.0)),
            accel_weight_band=f('accel_weight_band', dp.accel_weight_band,
                                _desc('|1 - |a|/g| where the accel weight reaches 0 [-]',
                                      0.01, 10.0)),
            gravity=f('gravity', dp.gravity, _desc('gravity magnitude [m/s^2]', 1.0, 20.0)),
            integral_limit=f('integral_limit', dp.integral_limit,
                             _desc('max gyro bias estimate per axis [rad/s]', 0.0, 10.0)),
            declination=f('declination', dp.declination,
                          _desc('magnetic declination, east positive [rad]', -math.pi, math.pi)),
            use_mag=f('use_mag', dp.use_mag, _desc('use the magnetometer for yaw')),
            second_order=f('second_order', dp.second_order,
                           _desc('second-order kinematic update (false = thesis eq. 3.32)')),
            mode=f('mode', dp.mode, _desc("drift correction: 'robust' or 'thesis' "
                                          '(eq. 3.32-3.49, fixed PI gains)')),
            startup_time=f('startup_time', dp.startup_time, _desc(
                'robust: start-up phase (gyro bias averaged while still) [s]', 0.0, 60.0)),
            kp_startup=f('kp_startup', dp.kp_startup, _desc(
                'robust: roll/pitch P gain in the start-up phase [rad/s per rad]', 0.0, 100.0)),
            still_rate=f('still_rate', dp.still_rate, _desc(
                'robust: low-passed gyro deviation that ends the still average [rad/s]',
                0.0, 10.0)),
            kp_min=f('kp_min', dp.kp_min, _desc(
                'robust: roll/pitch P gain at zero accelerometer trust [rad/s per rad]',
                0.0, 100.0)),
            accel_noise=f('accel_noise', dp.accel_noise, _desc(
                'robust: |a|/g - 1 RMS that halves the accelerometer trust [-]', 1e-6, 10.0)),
            accel_error_ref=f('accel_error_ref', dp.accel_error_ref, _desc(
                'robust: roll/pitch disagreement RMS that halves the trust [rad]', 1e-6, 10.0)),
            trust_tau=f('trust_tau', dp.trust_tau, _desc(
                'robust: time constant of the trust statistics [s]', 1e-3, 100.0)),
            ki_rate_band=f('ki_rate_band', dp.ki_rate_band, _desc(
                'robust: body rate at which the bias integral stops [rad/s]', 1e-6, 100.0)),
            k_align=f('k_align', dp.k_align, _desc(
                'robust: accelerometer misalignment adaptation gain [1/rad], 0 = off',
                0.0, 1000.0)),
            align_limit=f('align_limit', dp.align_limit, _desc(
                'robust: max accelerometer misalignment estimate per axis [rad]', 0.0, 0.5)),
        )
        if p['mode'].value not in dcm.MODES:
            raise ValueError(
                f"parameter mode = {p['mode'].value!r} must be one of {', '.join(dcm.MODES)}")
        self.params = dcm.DcmParams(**{k: v.value for k, v in p.items()})
        self.max_dt = f('max_dt', 0.1, _desc(
            'longer stamp gaps are not integrated [s]', 0.001, 10.0)).value
        self.mag_timeout = f('mag_timeout', 0.5, _desc(
            'magnetometer samples older than this are not used [s]', 0.0, 10.0)).value
        self.init_average = f('init_average', 0.25, _desc(
            'average this long of samples for the initial attitude [s]', 0.0, 10.0)).value
        self.init_mag_wait = f('init_mag_wait', 1.0, _desc(
            'wait this long for a magnetometer sample before initialising without one [s]',
            0.0, 60.0)).value
        self.reset_jump = f('reset_on_backwards_jump', 1.0, _desc(
            'a stamp this far backwards is a time reset: re-initialise [s]', 0.0, 1e6)).value
        sd_rp = f('orientation_stddev_rp', 0.02, _desc(
            'reported roll/pitch standard deviation [rad]', 0.0, 10.0)).value
        sd_y = f('orientation_stddev_yaw', 0.05, _desc(
            'reported yaw standard deviation [rad]', 0.0, 10.0)).value
        self.cov = [sd_rp ** 2, 0.0, 0.0, 0.0, sd_rp ** 2, 0.0, 0.0, 0.0, sd_y ** 2]
        self.limits = dict(
            gyro_limit=f('gyro_limit', dcm.GYRO_LIMIT, _desc(
                'gyro magnitudes above this are rejected [rad/s]', 0.0, 1e3)).value,
            accel_limit=f('accel_limit', dcm.ACCEL_LIMIT, _desc(
                'accel magnitudes above this are rejected [m/s^2]', 0.0, 1e4)).value,
            mag_limit=f('mag_limit', dcm.MAG_LIMIT, _desc(
                'magnetic field magnitudes above this are rejected [T]', 0.0, 1.0)).value)

        self.state = None
        self.last_t = None
        self.first_t = None
        # (t, (x, y, z)) of the last 0.5 s of /imu/mag at 100 Hz; each IMU sample takes the
        # newest stamped before it (dcm.sample_before), whatever the arrival order
        self.mags = collections.deque(maxlen=50)
        self._warned = set()
        self._gap_logged = None     # (stamp, gap) of the last gap warning [s]
        # Best effort like every sensor stream, but with room for 0.5 s of samples: the filter
        # integrates every sample, so a callback delayed by a busy CPU must not lose any.
        # `reliable: true` (replays, tests in lockstep) makes /imu/data_raw, /imu/mag and
        # /imu/data reliable instead.
        reliable = f('reliable', False, _desc(
            'reliable QoS on /imu/data_raw, /imu/mag and /imu/data (lockstep replay)')).value
        rel = ReliabilityPolicy.RELIABLE if reliable else qos_profile_sensor_data.reliability
        self.pub = self.create_publisher(
            Imu, '/imu/data', QoSProfile(depth=100, reliability=rel) if reliable
            else qos_profile_sensor_data)
        sensor_queue = QoSProfile(depth=100, reliability=rel,
                                  durability=qos_profile_sensor_data.durability)
        self.create_subscription(Imu, '/imu/data_raw', self.on_imu, sensor_queue)
        self.create_subscription(MagneticField, '/imu/mag', self.on_mag, sensor_queue)

    def warn_once(self, kind, text):
        if kind not in self._warned:
            self._warned.add(kind)
            self.get_logger().warning(f'{text} (further such samples are dropped silently)')

    def on_mag(self, msg: MagneticField):
        m = cv.vec3(msg.magnetic_field)
        problem = dcm.sample_problem(None, None, m, **self.limits)
        if problem is None and math.sqrt(sum(c * c for c in m)) <= 0.0:
            problem = 'zero mag'
        if problem:
            self.warn_once('mag:' + problem, f'/imu/mag: {problem}; sample dropped')
            return
        self.mags.append((cv.stamp_to_sec(msg.header.stamp), m))

    def on_imu(self, msg: Imu):
        t = cv.stamp_to_sec(msg.header.stamp)
        gyro = cv.vec3(msg.angular_velocity)
        accel = cv.vec3(msg.linear_acceleration)
        problem = dcm.sample_problem(gyro, accel, None, **self.limits)
        if problem:
            self.warn_once('imu:' + problem, f'/imu/data_raw: {problem}; sample dropped')
            return
        mag_sample = dcm.sample_before(self.mags, t, self.mag_timeout)
        mag = mag_sample[1] if mag_sample else None
        if self.state is None:
            self._initialise(t, accel, mag_sample, msg)
            return
        dt = t - self.last_t
        if dt <= 0.0:
            if dt < -self.reset_jump:
                self.get_logger().warning(
                    f'/imu/data_raw stamp jumped back {-dt:.3f} s: time reset, '
                    're-initialising the attitude')
                self.state = None
                self.first_t = None
                self._initialise(t, accel, mag_sample, msg)
                return
            kind = 'repeated' if dt == 0.0 else 'backwards'
            self.warn_once('imu:' + kind, f'/imu/data_raw: {kind} stamp ({dt * 1e3:.3f} ms); '
                           'sample dropped')
            return
        self.last_t = t
        if dt > self.max_dt:
            # One line per gap (an episode, not a per-sample problem), at most one per
            # GAP_LOG_PERIOD of stamp time unless it is twice as long as the last one logged.
            if (self._gap_logged is None or t - self._gap_logged[0] >= GAP_LOG_PERIOD
                    or dt > 2.0 * self._gap_logged[1]):
                self._gap_logged = (t, dt)
                self.get_logger().warning(f'/imu/data_raw: gap of {dt:.3f} s > max_dt '
                                          f'{self.max_dt:.3f} s not integrated; estimate '
                                          'resumes')
            self.pub.publish(cv.imu_estimate_msg(msg, self.state, self.cov))
            return
        self.state = dcm.update(self.state, gyro, accel, mag, dt, self.params)
        self.pub.publish(cv.imu_estimate_msg(msg, self.state, self.cov))

    def _initialise(self, t, accel, mag_sample, msg):
        if self.first_t is None:
            self.first_t = t
            self._init_acc, self._init_mag = [], {}
        # Average the first init_average seconds of samples: one noisy sample would start
        # the estimate a degree or more off in tilt and heading.
        self._init_acc.append(accel)
        if mag_sample is not None:
            self._init_mag[mag_sample[0]] = mag_sample[1]
        if t - self.first_t < self.init_average:
            return
        if not self._init_mag and self.params.use_mag and t - self.first_t < self.init_mag_wait:
            return      # wait a little for a magnetometer sample
        accel = [sum(c) / len(self._init_acc) for c in zip(*self._init_acc)]
        mags = list(self._init_mag.values())
        mag = [sum(c) / len(mags) for c in zip(*mags)] if mags else None
        try:
            self.state = dcm.initial_state(accel, mag if self.params.use_mag else None,
                                           self.params)
        except ValueError as exc:
            self.warn_once('imu:init', f'cannot initialise from /imu/data_raw: {exc}')
            return
        if mag is None and self.params.use_mag:
            self.get_logger().warning('no /imu/mag sample: initialised with yaw = 0')
        r, p, y = dcm.euler_zyx(self.state.r)
        self.get_logger().info(f'attitude initialised: roll {math.degrees(r):.1f} pitch '
                               f'{math.degrees(p):.1f} yaw {math.degrees(y):.1f} deg')
        self.last_t = t
        self.pub.publish(cv.imu_estimate_msg(msg, self.state, self.cov))


def main(args=None):
    return startup.run('dcm_node', DcmNode, args)


if __name__ == '__main__':
    sys.exit(main())
