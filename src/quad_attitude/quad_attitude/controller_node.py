"""controller_node: two-loop PID attitude controller -> /motors/command.

One control step per /imu/data_raw sample; the MotorCommand carries that sample's stamp
(quad_sim's lockstep waits for exactly that). Inputs:

* ``/imu/data_raw``: body rates. The gyro bias is removed with the DCM's estimate (the
  difference between a raw sample and the /imu/data sample with the same stamp), so the rate
  loop uses the drift-corrected gyro as on the autopilot.
* ``/imu/data``: DCM attitude (source IMU). ``/vslam/pose``: vision attitude (source VISION).
* ``/rc/in``: sticks, throttle, ch 5 attitude source (>= 1500 us vision).

A raw sample is answered once the /imu/data attitude with its stamp has arrived (the DCM runs
on the same sample), so the step uses the newest attitude whatever the CPU load; if none comes
within ``imu_sync_timeout`` wall seconds it is answered with the latest attitude (logged once),
and later samples are answered at once until /imu/data comes again. Before the first
attitude, or once it is older than ``attitude_timeout``, there is no wait either.

Attitude source: parameter ``attitude_source`` = 'rc' (default: chosen by ch 5), 'imu' or
'vision'. Exactly one is active. A vision pose older than ``vision_timeout`` (imu stamp - pose
stamp) is stale: the IMU is used and the node says so once per episode. A vision roll or pitch
more than ``vision_max_disagreement_deg`` from the IMU attitude (a diverged V-SLAM) is not
used either, until it agrees again for ``vision_agree_s``; ControllerStatus then shows
source_requested VISION, source_active IMU, vision_stale false.

Times are message stamps. RC lost (no /rc/in for ``rc_timeout``): failsafe. The reference
becomes level (roll = pitch = 0, yaw held), the throttle is limited to
``failsafe_throttle_us`` (below hover: a slow descent in free flight) and after
``failsafe_disarm_s`` the motors stop. When RC returns, normal control resumes from the
sticks (throttle low -> disarmed). Before any RC message the controller is disarmed.
An attitude older than ``attitude_timeout`` (or none yet) also keeps the motors stopped.
"""
import collections
import math
import sys
import time

from geometry_msgs.msg import PoseStamped
from quad_attitude import controller as ctl
from quad_attitude import conversions as cv
from quad_attitude import dcm
from quad_attitude import startup
from quad_attitude.startup import describe as _desc, GAP_LOG_PERIOD
from quad_interfaces.msg import ControllerStatus, MotorCommand, RcChannels
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import Imu

IMU, VISION = ControllerStatus.SOURCE_IMU, ControllerStatus.SOURCE_VISION
RC_MIN_US, RC_MAX_US = 800, 2200     # pulses outside this are not a receiver reading


class ControllerNode(Node):

    def __init__(self):
        super().__init__('controller_node')
        f = self.declare_parameter
        gains = {}
        for axis in ctl.AXES:
            g0 = ctl.TABLE_34[axis]
            gains[axis] = ctl.AxisGains(
                kp=f(f'{axis}.kp', g0.kp, _desc(f'{axis} angle gain Kp [1/s]', 0.0, 1e3)).value,
                ki=f(f'{axis}.ki', g0.ki, _desc(
                    f'{axis} integral gain Ki [1/s^2]', 0.0, 1e3)).value,
                kd=f(f'{axis}.kd', g0.kd, _desc(f'{axis} rate gain Kd [N s/rad]', 0.0, 1e3)).value,
                i_limit=f(f'{axis}.i_limit', g0.i_limit, _desc(
                    f'{axis} clamp of Ki*integral [rad/s]', 0.0, 1e3)).value,
                rate_limit=f(f'{axis}.rate_limit', g0.rate_limit, _desc(
                    f'{axis} rate command clamp [rad/s]', 0.0, 1e3)).value,
                u_limit=f(f'{axis}.u_limit', g0.u_limit, _desc(
                    f'{axis} output clamp (force-equivalent torque) [N]', 0.0, 1e3)).value)
        v0 = ctl.VehicleParams()
        vehicle = ctl.VehicleParams(
            b=f('b', v0.b, _desc('thrust coefficient [N/rpm^2]', 0.0, 1.0)).value,
            d=f('d', v0.d, _desc('drag coefficient [N m/rpm^2]', 0.0, 1.0)).value,
            arm=f('arm', v0.arm, _desc('arm length [m]', 0.0, 10.0)).value,
            map_slope=f('motor_map_slope', v0.map_slope,
                        _desc('motor map rpm per us', 0.0, 1e3)).value,
            map_offset=f('motor_map_offset', v0.map_offset,
                         _desc('motor map offset [rpm]', -1e5, 1e5)).value,
            pwm_min=f('pwm_min', v0.pwm_min, ParameterDescriptor(
                description='stopped pulse [us]')).value,
            pwm_idle=f('pwm_idle', v0.pwm_idle, ParameterDescriptor(
                description='lowest armed pulse [us]')).value,
            pwm_max=f('pwm_max', v0.pwm_max, ParameterDescriptor(
                description='highest pulse [us]')).value,
            rpm_max=f('rpm_max', v0.rpm_max, _desc('rotor speed limit [rpm]', 0.0, 1e5)).value)
        c0 = ctl.ControllerParams()
        yaw_mode = f('yaw_mode', c0.yaw_mode, ParameterDescriptor(
            description="'heading' (absolute heading reference) or 'rate'")).value
        if yaw_mode not in ('heading', 'rate'):
            self.get_logger().error(f"yaw_mode {yaw_mode!r} unknown: using 'heading'")
            yaw_mode = 'heading'
        sign = list(f('rc_sign', list(c0.rc_sign), ParameterDescriptor(
            description='stick signs roll, pitch, yaw (+1 / -1)')).value)
        if len(sign) != 3:
            self.get_logger().error('rc_sign needs 3 entries: using [1, 1, 1]')
            sign = [1.0, 1.0, 1.0]
        self.params = ctl.ControllerParams(
            gains=gains, vehicle=vehicle,
            max_angle=math.radians(f('max_angle_deg', 20.0, _desc(
                'roll/pitch reference at full stick [deg]', 0.0, 90.0)).value),
            yaw_mode=yaw_mode,
            yaw_max_angle=math.radians(f('yaw_max_angle_deg', 90.0, _desc(
                'heading mode: yaw reference at full stick [deg]', 0.0, 180.0)).value),
            yaw_center=math.radians(f('yaw_center_deg', 0.0, _desc(
                'heading mode: yaw reference at centred stick [deg]', -180.0, 180.0)).value),
            yaw_rate_max=math.radians(f('yaw_rate_max_deg', 90.0, _desc(
                'rate mode: yaw rate at full stick [deg/s]', 0.0, 1e3)).value),
            rc_sign=tuple(float(s) for s in sign),
            throttle_cutoff_us=f('throttle_cutoff_us', 1040.0, _desc(
                'throttle at or below this: disarmed [us]', 900.0, 2000.0)).value)
        self.source_param = f('attitude_source', 'rc', ParameterDescriptor(
            description="'rc' (channel 5), 'imu' or 'vision'")).value
        if self.source_param not in ('rc', 'imu', 'vision'):
            self.get_logger().error(f'attitude_source {self.source_param!r} unknown: using rc')
            self.source_param = 'rc'
        self.vision_timeout = f('vision_timeout', 0.3, _desc(
            'vision pose older than this (imu stamp - pose stamp) is stale [s]', 0.0, 10.0)).value
        self.vision_max_disagree = math.radians(f('vision_max_disagreement_deg', 15.0, _desc(
            'vision roll or pitch further than this from the IMU attitude is not used; '
            '0 = no check [deg]', 0.0, 180.0)).value)
        self.vision_sustained_disagree = math.radians(f(
            'vision_sustained_disagreement_deg', 5.0, _desc(
                'vision roll or pitch further than this from the IMU attitude for '
                'vision_sustained_s is not used either (a filter locked onto a wrong attitude); '
                '0 = no check [deg]', 0.0, 180.0)).value)
        self.vision_sustained_s = f('vision_sustained_s', 0.5, _desc(
            'see vision_sustained_disagreement_deg [s]', 0.0, 10.0)).value
        self.vision_agree_s = f('vision_agree_s', 0.5, _desc(
            'after a disagreement, vision is used again once it agrees for this long [s]',
            0.0, 10.0)).value
        self.rc_timeout = f('rc_timeout', 0.5, _desc(
            'no /rc/in for this long (stamp time): failsafe [s]', 0.0, 10.0)).value
        self.attitude_timeout = f('attitude_timeout', 0.1, _desc(
            'IMU attitude older than this: motors stopped [s]', 0.0, 10.0)).value
        self.failsafe_throttle = f('failsafe_throttle_us', 1300.0, _desc(
            'throttle limit during RC failsafe [us]', 1000.0, 2000.0)).value
        self.failsafe_disarm_s = f('failsafe_disarm_s', 5.0, _desc(
            'RC failsafe lasting this long stops the motors [s]', 0.0, 1e3)).value
        self.max_dt = f('max_dt', 0.1, _desc(
            'longer gaps between IMU samples are not integrated [s]', 0.0, 10.0)).value
        self.sync_timeout = f('imu_sync_timeout', 0.02, _desc(
            'wait at most this long (wall clock) for the /imu/data sample of a raw sample '
            'before answering it with the latest attitude; 0 = no wait [s]', 0.0, 10.0)).value
        status_hz = f('status_rate_hz', 10.0, _desc('status publication rate [Hz]',
                                                    0.1, 100.0)).value

        self.state = ctl.ControllerState()
        self.att_imu = None          # (t, (roll, pitch, yaw))
        self.att_vision = None       # (t, (roll, pitch, yaw))
        self.bias = (0.0, 0.0, 0.0)  # gyro bias from the DCM [rad/s]
        self.raw_gyro = {}           # stamp (sec, nanosec) -> raw gyro, for the bias
        self.rc = None               # (t, channels)
        self.rc_was_valid = False
        self.failsafe_since = None
        self.last_t = None
        self.last_pwm = ctl.disarmed_output(vehicle)
        self.last_armed = False
        self.reference = (0.0, 0.0, 0.0)
        self.error = (0.0, 0.0, 0.0)
        self.status_key = None
        self.requested = IMU
        self.active = IMU
        self.vision_stale = False
        self.vision_disagrees = False
        self.vision_agree_since = None
        self.vision_apart_since = None  # stamp since which vision is beyond the sustained limit
        self.rc_failsafe = True
        self.last_stamp = None
        self._warned = set()
        self._gap_logged = None      # (stamp, gap) of the last IMU gap warning [s]
        self.pending = collections.deque()  # (wall time, raw Imu) waiting for its attitude
        self.sync_lost = False       # an attitude did not come in time: no wait until one does

        # reliable with 0.5 s of history: a slow recorder loses no command
        self.pub_cmd = self.create_publisher(MotorCommand, '/motors/command', 100)
        status_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_status = self.create_publisher(ControllerStatus, '/controller/status',
                                                status_qos)
        # Best effort like every sensor stream, with room for 0.5 s of samples: every
        # /imu/data_raw sample must be answered (lockstep waits for it), even when a busy CPU
        # delays this callback.
        sensor_queue = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability,
                                  durability=qos_profile_sensor_data.durability)
        self.create_subscription(Imu, '/imu/data_raw', self.on_raw, sensor_queue)
        self.create_subscription(Imu, '/imu/data', self.on_imu, sensor_queue)
        self.create_subscription(PoseStamped, '/vslam/pose', self.on_pose, 10)
        self.create_subscription(RcChannels, '/rc/in', self.on_rc, 10)
        self.create_timer(1.0 / status_hz, self.publish_status)
        self.sync_timer = None
        if self.sync_timeout > 0.0:
            # wall clock: under use_sim_time a lockstep sim's clock waits for this answer
            self.sync_timer = self.create_timer(self.sync_timeout, self.on_sync_timeout,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME),
                                                autostart=False)
        self.publish_status()

    # -- helpers --------------------------------------------------------------------------
    def warn_once(self, kind, text):
        if kind not in self._warned:
            self._warned.add(kind)
            self.get_logger().warning(f'{text} (further such messages are dropped silently)')

    def publish_status(self):
        stamp = self.last_stamp if self.last_stamp is not None else self.get_clock().now().to_msg()
        self.pub_status.publish(cv.controller_status_msg(
            stamp, self.requested, self.active, self.vision_stale, self.rc_failsafe,
            self.last_armed, self.reference, self.error))

    # -- inputs ---------------------------------------------------------------------------
    def on_rc(self, msg: RcChannels):
        ch = list(msg.channels_us)
        if len(ch) < 4 or any(c == 0 for c in ch[:4]):
            self.warn_once('rc:short', f'/rc/in: channels 1-4 missing ({len(ch)} channels); '
                           'message dropped')
            return
        if any(not RC_MIN_US <= c <= RC_MAX_US for c in ch[:4]):
            self.warn_once('rc:range', f'/rc/in: pulse outside {RC_MIN_US}-{RC_MAX_US} us '
                           f'({ch[:4]}); message dropped')
            return
        t = cv.stamp_to_sec(msg.header.stamp)
        if t == 0.0 and self.last_t is not None:
            self.warn_once('rc:stamp', '/rc/in: zero stamp; using the latest IMU stamp')
            t = self.last_t
        self.rc = (t, ch)

    def on_imu(self, msg: Imu):
        try:
            att = cv.quat_to_euler(cv.quat_tuple(msg.orientation))
        except ValueError as exc:
            self.warn_once('imu:quat', f'/imu/data: {exc}; message dropped')
            return
        t = cv.stamp_to_sec(msg.header.stamp)
        self.att_imu = (t, att)
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        raw = self.raw_gyro.get(key)
        w = cv.vec3(msg.angular_velocity)
        if raw is not None and all(math.isfinite(x) for x in w):
            self.bias = tuple(r - c for r, c in zip(raw, w))
        self.sync_lost = False
        while self.pending and cv.stamp_to_sec(self.pending[0][1].header.stamp) <= t:
            self.step(self.pending.popleft()[1])
        if not self.pending and self.sync_timer is not None:
            self.sync_timer.cancel()

    def on_pose(self, msg: PoseStamped):
        try:
            att = cv.quat_to_euler(cv.quat_tuple(msg.pose.orientation))
        except ValueError as exc:
            self.warn_once('pose:quat', f'/vslam/pose: {exc}; message dropped')
            return
        self.att_vision = (cv.stamp_to_sec(msg.header.stamp), att)

    # -- control step ---------------------------------------------------------------------
    def on_raw(self, msg: Imu):
        t = cv.stamp_to_sec(msg.header.stamp)
        self.last_stamp = msg.header.stamp
        gyro = cv.vec3(msg.angular_velocity)
        problem = dcm.sample_problem(gyro, None, None)
        if problem:
            # The lockstep still needs an answer for this stamp: repeat the last command.
            self.warn_once('raw:' + problem, f'/imu/data_raw: {problem}; last command repeated')
            self.pub_cmd.publish(cv.motor_command_msg(msg.header, self.last_pwm,
                                                      self.last_armed))
            return
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self.raw_gyro[key] = gyro
        if len(self.raw_gyro) > 64:
            self.raw_gyro.pop(next(iter(self.raw_gyro)))
        # Wait for the DCM's answer, unless it will not come: no DCM output yet or for a while,
        # sync lost, or an accelerometer reading the DCM drops.
        imu = self.att_imu
        if (self.sync_timer is not None and not self.sync_lost and imu is not None
                and imu[0] < t <= imu[0] + self.attitude_timeout
                and not dcm.sample_problem(None, cv.vec3(msg.linear_acceleration))):
            if not self.pending:
                self.sync_timer.reset()
            self.pending.append((time.monotonic(), msg))
        else:
            self.flush_pending()
            self.step(msg)

    def flush_pending(self):
        while self.pending:
            self.step(self.pending.popleft()[1])
        if self.sync_timer is not None:
            self.sync_timer.cancel()

    def on_sync_timeout(self):
        """No /imu/data within imu_sync_timeout: answer with the latest attitude, and stop
        waiting until /imu/data comes again (a stopped DCM costs one timeout, not one each)."""
        if self.pending and self.pending[0][0] <= time.monotonic() - self.sync_timeout:
            self.sync_lost = True
            self.warn_once('sync', f'no /imu/data within {self.sync_timeout} s of the raw '
                           'sample it answers; stepping with the latest attitude until it '
                           'comes again')
            self.flush_pending()

    def step(self, msg: Imu):
        """One control step for a (checked) raw sample; publishes its MotorCommand."""
        t = cv.stamp_to_sec(msg.header.stamp)
        gyro = cv.vec3(msg.angular_velocity)
        dt = 0.0 if self.last_t is None else t - self.last_t
        if dt < 0.0:
            self.warn_once('raw:dt', f'/imu/data_raw: stamp step {dt:.3f} s outside '
                           f'(0, {self.max_dt}] s; integrators not advanced')
            dt = 0.0
        elif dt > self.max_dt:
            # a gap is an episode: one line each, at most one per GAP_LOG_PERIOD of stamps
            # unless twice as long as the last one logged
            if (self._gap_logged is None or t - self._gap_logged[0] >= GAP_LOG_PERIOD
                    or dt > 2.0 * self._gap_logged[1]):
                self._gap_logged = (t, dt)
                self.get_logger().warning(f'/imu/data_raw: gap of {dt:.3f} s outside '
                                          f'(0, {self.max_dt}] s; integrators not advanced')
            dt = 0.0
        if self.last_t is None or t > self.last_t:
            self.last_t = t

        rates = tuple(g - b for g, b in zip(gyro, self.bias))
        pwm, armed = self.control(t, rates, dt)
        self.last_pwm, self.last_armed = pwm, armed
        self.pub_cmd.publish(cv.motor_command_msg(msg.header, pwm, armed))
        key = (self.requested, self.active, self.vision_stale, self.rc_failsafe, armed)
        if key != self.status_key:
            self.status_key = key
            self.publish_status()

    def _select_source(self, t, ch):
        if self.source_param == 'imu':
            req = IMU
        elif self.source_param == 'vision':
            req = VISION
        else:
            req = VISION if ch is not None and len(ch) >= 5 and ch[4] >= 1500 else IMU
        self.requested = req
        stale = False
        if req == VISION:
            stale = (self.att_vision is None or t - self.att_vision[0] > self.vision_timeout)
            if stale and not self.vision_stale:
                age = 'none received' if self.att_vision is None else \
                    f'age {t - self.att_vision[0]:.3f} s'
                self.get_logger().warning(f'vision pose stale ({age} > {self.vision_timeout} s): '
                                          'falling back to the IMU attitude')
            elif not stale and self.vision_stale:
                self.get_logger().info('vision pose fresh again: using the vision attitude')
        self.vision_stale = stale
        bad = req == VISION and not stale and self._vision_disagrees(t)
        self.active = VISION if req == VISION and not stale and not bad else IMU
        return self.att_vision if self.active == VISION else self.att_imu

    def _vision_disagrees(self, t):
        """True while the vision roll/pitch is implausible against the IMU (a diverged filter).

        A disagreement starts when vision and IMU roll or pitch differ by more than
        vision_max_disagreement_deg, or by more than vision_sustained_disagreement_deg for
        vision_sustained_s (stamps), and ends when they agree (within the sustained limit)
        for vision_agree_s.
        """
        imu = self.att_imu
        if self.vision_max_disagree <= 0.0 or imu is None or \
                t - imu[0] > max(self.attitude_timeout, self.vision_timeout):
            return self.vision_disagrees
        vis = self.att_vision[1]
        diff = max(abs(math.remainder(vis[i] - imu[1][i], 2.0 * math.pi)) for i in (0, 1))
        sustained = self.vision_sustained_disagree
        apart = sustained > 0.0 and diff > sustained
        if not apart:
            self.vision_apart_since = None
        elif self.vision_apart_since is None:
            self.vision_apart_since = t
        reason = None
        if diff > self.vision_max_disagree:
            reason = f'> {math.degrees(self.vision_max_disagree):.1f}'
        elif apart and t - self.vision_apart_since >= self.vision_sustained_s:
            reason = (f'> {math.degrees(sustained):.1f} for {self.vision_sustained_s} s')
        if reason is not None:
            self.vision_agree_since = None
            if not self.vision_disagrees:
                self.vision_disagrees = True
                self.get_logger().warning(
                    f'vision attitude disagrees with the IMU by {math.degrees(diff):.1f} deg '
                    f'({reason}): falling back to the IMU attitude')
        elif self.vision_disagrees:
            if apart or diff > self.vision_max_disagree:
                self.vision_agree_since = None
            elif self.vision_agree_since is None:
                self.vision_agree_since = t
            if self.vision_agree_since is not None and \
                    t - self.vision_agree_since >= self.vision_agree_s:
                self.vision_disagrees = False
                self.get_logger().info('vision attitude agrees with the IMU again: using the '
                                       'vision attitude')
        return self.vision_disagrees

    def control(self, t, rates, dt):
        p = self.params
        rc_ok = self.rc is not None and t - self.rc[0] <= self.rc_timeout
        ch = self.rc[1] if self.rc is not None else None
        if rc_ok:
            if self.rc_failsafe and self.rc_was_valid:
                self.get_logger().info('RC back: failsafe cleared')
            self.rc_failsafe = False
            self.rc_was_valid = True
            self.failsafe_since = None
        else:
            if not self.rc_failsafe and self.rc_was_valid:
                self.get_logger().warning(
                    f'RC lost (no /rc/in for > {self.rc_timeout} s): failsafe, level attitude, '
                    f'throttle <= {self.failsafe_throttle:.0f} us, motors stop after '
                    f'{self.failsafe_disarm_s} s')
            if self.failsafe_since is None:
                self.failsafe_since = t
            self.rc_failsafe = True

        att = self._select_source(t, ch if rc_ok else None)
        att_limit = self.vision_timeout if self.active == VISION else self.attitude_timeout
        if att is not None and t - att[0] > att_limit:
            att = None
        if att is None:
            self.warn_once('att:none', 'no recent attitude estimate: motors stopped')
        attitude = att[1] if att is not None else (0.0, 0.0, 0.0)

        if rc_ok:
            ref = ctl.rc_reference(ch, self.state.yaw_ref, dt, p)
            throttle = float(ch[2])
            armed = True     # ctl.step disarms at or below the throttle cutoff
        elif self.rc_was_valid and self.state.armed and \
                t - self.failsafe_since < self.failsafe_disarm_s:
            ref = (0.0, 0.0, self.reference[2])
            throttle = min(float(ch[2]), self.failsafe_throttle)
            armed = True
        else:
            ref = (0.0, 0.0, self.reference[2])
            throttle = p.vehicle.pwm_min
            armed = False
        armed = armed and att is not None
        self.state = self.state._replace(yaw_ref=ref[2])
        self.state, out = ctl.step(self.state, attitude, rates, ref, throttle, dt, p, armed)
        if not out.armed and p.yaw_mode == 'rate':
            self.state = self.state._replace(yaw_ref=attitude[2])
        self.reference = ref
        self.error = out.error
        return out.pwm_us, out.armed


def main(args=None):
    return startup.run('controller_node', ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
