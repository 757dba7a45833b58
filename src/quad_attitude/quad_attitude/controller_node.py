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
same command again.

/controller/status: from the control step on a change of source, staleness, failsafe or arming
and on every 1/status_rate_hz boundary of the stamps (so its rows are the same on every
lockstep run), and from a timer (stamped with the latest raw sample) only while no sample is
stepped. Parameters: quad_attitude.parameters.CONTROLLER_NODE.
"""
import collections
import math
import sys
import time

from geometry_msgs.msg import PoseStamped
from quad_common.node import declare, reliable, run, sensor_data, stamp_to_s, WarnOnce
from quad_interfaces.msg import ControllerStatus, MotorCommand, RcChannels
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu

from . import controller as ctl
from . import conversions as cv
from . import dcm
from .events import log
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
        self.att_imu = None          # Stamped: the latest /imu/data attitude
        self.rc = StampHistory()     # Stamped channels by stamp
        self.vision = StampHistory()     # Stamped vision attitudes by stamp
        self.vision_delay_ns = int(round(values['vision_delay'] * 1e9))
        self.bias = (0.0, 0.0, 0.0)  # gyro bias from the DCM [rad/s]
        self.raw_gyro = {}           # stamp (sec, nanosec) -> raw gyro, for the bias
        self.imu_rate = None         # (stamp (sec, nanosec), rate) of the latest /imu/data
        self.last_pwm = ctl.disarmed_output(self.params.vehicle)
        self.last_armed = False
        self.reference = self.error = (0.0, 0.0, 0.0)
        self.status_key = None
        self.status_period_ns = int(round(1e9 / values['status_rate_hz']))
        self.status_slot = None      # stamp // status period of the last step's status
        self.idle_ticks = 0          # status timer calls since the last control step
        self.last_stamp = None       # latest raw sample received
        self.last_step_stamp = self.last_step_ns = None     # latest sample stepped
        self.pending = collections.deque()  # (wall time, raw Imu) waiting for its attitude
        self.sync_lost = False       # an attitude did not come in time: no wait until one does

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
        if ns == 0 and self.last_step_ns is not None:
            self.warn_once('rc:stamp', '/rc/in: zero stamp; using the latest IMU stamp')
            t, ns = stamp_to_s(self.last_step_stamp), self.last_step_ns
        self.rc.add(ns, Stamped(t, ch))

    def on_imu(self, msg: Imu):
        try:
            att = cv.quat_to_euler(msg.orientation)
        except ValueError as exc:
            self.warn_once('imu:quat', f'/imu/data: {exc}; message dropped')
            return
        t = stamp_to_s(msg.header.stamp)
        self.att_imu = Stamped(t, att)
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self.imu_rate = (key, cv.vec3(msg.angular_velocity))
        self.update_bias(key)
        self.sync_lost = False
        while self.pending and stamp_to_s(self.pending[0][1].header.stamp) <= t:
            self.step(self.pending.popleft()[1])
        if not self.pending and self.sync_timer is not None:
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
        if ns == self.last_step_ns:
            # the sample stepped last, again (a lockstep sim re-sends one it has not seen
            # answered yet): the same answer, not a second step
            self.pub_cmd.publish(cv.motor_command_msg(msg.header, self.last_pwm,
                                                      self.last_armed))
            return
        if any(stamp_ns(p.header.stamp) == ns for _, p in self.pending):
            return      # already waiting for its attitude: answered once it comes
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
        self.update_bias(key)       # /imu/data of this stamp may have come first
        # Wait for the DCM's answer, unless it will not come: no DCM output yet or for a while,
        # sync lost, or an accelerometer reading the DCM drops.
        imu = self.att_imu
        if (self.sync_timer is not None and not self.sync_lost and imu is not None
                and imu.t < t <= imu.t + self.sup.cfg.attitude_timeout
                and not dcm.sample_problem(None, cv.vec3(msg.linear_acceleration))):
            if not self.pending:
                self.sync_timer.reset()
            self.pending.append((time.monotonic(), msg))
        else:
            self.flush_pending()
            self.step(msg)

    def update_bias(self, key):
        """The DCM's gyro bias from the raw and the /imu/data sample of one stamp, whichever
        came first (so a step's bias does not depend on the order they arrived in)."""
        raw = self.raw_gyro.get(key)
        if raw is not None and self.imu_rate is not None and self.imu_rate[0] == key \
                and all(math.isfinite(x) for x in self.imu_rate[1]):
            self.bias = tuple(r - c for r, c in zip(raw, self.imu_rate[1]))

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
        ns = stamp_ns(msg.header.stamp)
        self.last_step_stamp, self.last_step_ns = msg.header.stamp, ns
        self.idle_ticks = 0
        d = self.sup.step(stamp_to_s(msg.header.stamp), self.rc.before(ns), self.att_imu,
                          self.vision.before(ns - self.vision_delay_ns), self.state.armed)
        log(d.events, self.get_logger(), self.warn_once)
        rates = tuple(g - b for g, b in zip(cv.vec3(msg.angular_velocity), self.bias))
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
