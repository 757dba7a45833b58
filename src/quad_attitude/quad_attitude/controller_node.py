"""controller_node: two-loop PID attitude controller -> /motors/command, /controller/status.

Converts messages and calls the cores: quad_attitude.supervisor.Supervisor decides what to
fly (source selection, vision plausibility, stale inputs, RC failsafe, disarm; see there)
and quad_attitude.controller flies it. One control step per /imu/data_raw sample; the
MotorCommand carries that sample's stamp (quad_sim's lockstep waits for exactly that).

* ``/imu/data_raw``: body rates. The gyro bias is removed with the DCM's estimate (the
  difference between a raw sample and the /imu/data sample with the same stamp), so the rate
  loop uses the drift-corrected gyro as on the autopilot.
* ``/imu/data``: DCM attitude (source IMU). ``/vslam/pose``: vision attitude (source VISION).
* ``/rc/in``: sticks, throttle, ch 5 attitude source, as in quad_common.contract.

The step for the raw sample stamped t uses the newest /rc/in stamped before t and the newest
/vslam/pose stamped more than ``vision_delay`` before t (quad_attitude.supervisor
StampHistory), not the newest that arrived: results depend on stamps only. In quad_sim's
lockstep the RC sample of t is published after the IMU sample of t, and a frame's pose is
guaranteed only from t_frame + vision_delay on (sim_node waits for its /vslam/status then),
so with ``vision_delay`` set to sim_node's every run of the same flight is the same; on a
vehicle (0, the default) poses are used as they come, their stamps being the image times.
The RC and pose subscriptions are made first: messages that reached the node before the raw
sample are taken before it is stepped (the executor handles ready subscriptions in the order
they were made).

A raw sample is answered once the /imu/data attitude with its stamp has arrived (the DCM runs
on the same sample), so the step uses the newest attitude whatever the CPU load; if none comes
within ``imu_sync_timeout`` wall seconds it is answered with the latest attitude (logged once),
and later samples are answered at once until /imu/data comes again. Before the first
attitude, or once it is older than ``attitude_timeout``, there is no wait either. A bad raw
sample is answered with the last command, a repeated one (the stamp stepped last) with the
same command again. That pairing, and the gyro bias, are quad_attitude.imu_sync.ImuSync.

/controller/status: from the control step on a change of source, staleness, failsafe or arming
and on every 1/status_rate_hz boundary of the stamps (so its rows are the same on every
lockstep run), and from a timer (stamped with the latest raw sample) only while no sample is
stepped. Parameters: quad_attitude.parameters.CONTROLLER_NODE.
"""
import sys
import time

from geometry_msgs.msg import PoseStamped
from quad_common.events import log
from quad_common.node import declare, reliable, run, sensor_data, stamp_to_s, WarnOnce
from quad_interfaces.msg import ControllerStatus, MotorCommand, RcChannels
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu

from . import controller as ctl
from . import conversions as cv
from .imu_sync import BAD, IGNORE, ImuSync, REPEAT, WAIT
from .parameters import controller_config, CONTROLLER_NODE
from .supervisor import rc_problem, Stamped, StampHistory, Supervisor


def stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ControllerNode(Node):

    def __init__(self):
        super().__init__('controller_node')
        values = declare(self, CONTROLLER_NODE)
        self.params, sup_config, problems = controller_config(values)
        for text in problems:
            self.get_logger().error(text)
        self.sup = Supervisor(sup_config)
        self.sync_timeout = values['imu_sync_timeout']
        self.warn_once = WarnOnce(self.get_logger())

        self.state = ctl.ControllerState()
        self.sync = ImuSync(self.sync_timeout, sup_config.attitude_timeout)
        self.rc = StampHistory()     # Stamped channels by stamp
        self.vision = StampHistory()     # Stamped vision attitudes by stamp
        self.vision_delay_ns = int(round(values['vision_delay'] * 1e9))
        self.last_pwm = ctl.disarmed_output(self.params.vehicle)
        self.last_armed = False
        self.reference = self.error = (0.0, 0.0, 0.0)
        self.status_key = None
        self.status_period_ns = int(round(1e9 / values['status_rate_hz']))
        self.status_slot = None      # stamp // status period of the last step's status
        self.idle_ticks = 0          # status timer calls since the last control step
        self.last_stamp = None       # latest raw sample received
        self.last_step_stamp = None  # latest sample stepped (its ns: self.sync.last_ns)

        # reliable with 0.5 s of history: a slow recorder loses no command
        self.pub_cmd = self.create_publisher(MotorCommand, '/motors/command', reliable(100))
        self.pub_status = self.create_publisher(ControllerStatus, '/controller/status',
                                                reliable(1, latched=True))
        # RC and vision first: within one executor wait they are taken before the samples
        # (see the module doc).
        self.create_subscription(RcChannels, '/rc/in', self.on_rc, reliable(10))
        self.create_subscription(PoseStamped, '/vslam/pose', self.on_pose, reliable(10))
        # Best effort like every sensor stream, with room for 0.5 s of samples: every
        # /imu/data_raw sample must be answered (lockstep waits for it), even when a busy CPU
        # delays this callback.
        self.create_subscription(Imu, '/imu/data_raw', self.on_raw, sensor_data(100))
        self.create_subscription(Imu, '/imu/data', self.on_imu, sensor_data(100))
        self.create_timer(1.0 / values['status_rate_hz'], self.on_status_timer)
        self.sync_timer = None
        if self.sync_timeout > 0.0:
            # wall clock: under use_sim_time a lockstep sim's clock waits for this answer
            self.sync_timer = self.create_timer(self.sync_timeout, self.on_sync_timeout,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME),
                                                autostart=False)
        self.publish_status()

    def on_status_timer(self):
        """The status at status_rate_hz while no sample is stepped (the steps publish it
        otherwise): from the second timer call without a step on."""
        self.idle_ticks += 1
        if self.idle_ticks >= 2:
            self.publish_status()

    def publish_status(self, stamp=None):
        s = self.sup
        if stamp is None:
            stamp = (self.last_stamp if self.last_stamp is not None
                     else self.get_clock().now().to_msg())
        self.pub_status.publish(cv.controller_status_msg(
            stamp, s.requested, s.active, s.vision_stale, s.rc_failsafe, self.last_armed,
            self.reference, self.error))

    # -- inputs ---------------------------------------------------------------------------
    def on_rc(self, msg: RcChannels):
        ch = list(msg.channels_us)
        problem = rc_problem(ch)
        if problem:
            self.warn_once(*problem)
            return
        t, ns = stamp_to_s(msg.header.stamp), stamp_ns(msg.header.stamp)
        if ns == 0 and self.sync.last_ns is not None:
            self.warn_once('rc:stamp', '/rc/in: zero stamp; using the latest IMU stamp')
            t, ns = stamp_to_s(self.last_step_stamp), self.sync.last_ns
        self.rc.add(ns, Stamped(t, ch))

    def on_imu(self, msg: Imu):
        try:
            att = cv.quat_to_euler(msg.orientation)
        except ValueError as exc:
            self.warn_once('imu:quat', f'/imu/data: {exc}; message dropped')
            return
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        for sample in self.sync.on_estimate(key, stamp_to_s(msg.header.stamp), att,
                                            cv.vec3(msg.angular_velocity)):
            self.step(sample)
        if not self.sync.waiting and self.sync_timer is not None:
            self.sync_timer.cancel()

    def on_pose(self, msg: PoseStamped):
        try:
            att = cv.quat_to_euler(msg.pose.orientation)
        except ValueError as exc:
            self.warn_once('pose:quat', f'/vslam/pose: {exc}; message dropped')
            return
        self.vision.add(stamp_ns(msg.header.stamp), Stamped(stamp_to_s(msg.header.stamp), att))

    # -- control step ---------------------------------------------------------------------
    def on_raw(self, msg: Imu):
        t, ns = stamp_to_s(msg.header.stamp), stamp_ns(msg.header.stamp)
        waiting = self.sync.waiting
        action, out = self.sync.on_raw(ns, t, (msg.header.stamp.sec, msg.header.stamp.nanosec),
                                       cv.vec3(msg.angular_velocity),
                                       cv.vec3(msg.linear_acceleration), msg, time.monotonic())
        if action == REPEAT:
            # the sample stepped last, again (a lockstep sim re-sends one it has not seen
            # answered yet): the same answer, not a second step
            self.pub_cmd.publish(cv.motor_command_msg(msg.header, self.last_pwm,
                                                      self.last_armed))
            return
        if action == IGNORE:
            return      # already waiting for its attitude: answered once it comes
        self.last_stamp = msg.header.stamp
        if action == BAD:
            # The lockstep still needs an answer for this stamp: repeat the last command.
            self.warn_once('raw:' + out, f'/imu/data_raw: {out}; last command repeated')
            self.pub_cmd.publish(cv.motor_command_msg(msg.header, self.last_pwm,
                                                      self.last_armed))
        elif action == WAIT:
            if not waiting:
                self.sync_timer.reset()
        else:
            self._step_all(out)

    def _step_all(self, samples):
        for sample in samples:
            self.step(sample)
        if self.sync_timer is not None:
            self.sync_timer.cancel()

    def on_sync_timeout(self):
        """No /imu/data within imu_sync_timeout: answer with the latest attitude, and stop
        waiting until /imu/data comes again (a stopped DCM costs one timeout, not one each)."""
        timed_out, samples = self.sync.on_timer(time.monotonic())
        if timed_out:
            self.warn_once('sync', f'no /imu/data within {self.sync_timeout} s of the raw '
                           'sample it answers; stepping with the latest attitude until it '
                           'comes again')
            self._step_all(samples)

    def step(self, msg: Imu):
        """One control step for a (checked) raw sample; publishes its MotorCommand."""
        ns = stamp_ns(msg.header.stamp)
        self.last_step_stamp = msg.header.stamp
        self.sync.stepped(ns)
        self.idle_ticks = 0
        d = self.sup.step(stamp_to_s(msg.header.stamp), self.rc.before(ns), self.sync.att,
                          self.vision.before(ns - self.vision_delay_ns), self.state.armed)
        log(d.events, self.get_logger(), self.warn_once)
        rates = tuple(g - b for g, b in zip(cv.vec3(msg.angular_velocity), self.sync.bias))
        self.state, out, self.reference = ctl.supervised_step(
            self.state, d, rates, self.reference[2], self.params)
        self.error = out.error
        self.last_pwm, self.last_armed = out.pwm_us, out.armed
        self.pub_cmd.publish(cv.motor_command_msg(msg.header, out.pwm_us, out.armed))
        key = (d.source_requested, d.source_active, d.vision_stale, d.rc_failsafe, out.armed)
        slot = ns // self.status_period_ns
        if key != self.status_key or slot != self.status_slot:
            self.status_key, self.status_slot = key, slot
            self.publish_status(msg.header.stamp)


def main(args=None):
    return run('controller_node', ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
