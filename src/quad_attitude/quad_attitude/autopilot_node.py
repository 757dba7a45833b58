"""autopilot_node: the stable-mode outer loop for an autopilot that holds attitude itself.

With a real autopilot (ArduPilot, through bridge_node) there is no motor command to send:
ArduPilot's own rate loops and mixer fly the vehicle, in GUIDED_NOGPS on an attitude + thrust
target (SET_ATTITUDE_TARGET). This node is controller_node's replacement for that vehicle:

* ``/mavlink/attitude`` (the autopilot's own attitude, ENU/FLU): one step per sample, and the
  IMU attitude source; ``/vslam/pose``: the vision source; ``/rc/in``: sticks, ch 5 source
  (quad_common.contract), the same as controller_node.
* quad_attitude.supervisor.Supervisor decides with controller_node's rules (source switch,
  vision stale or disagreeing, RC failsafe); the reference comes from the sticks as for
  controller_node (quad_attitude.controller.rc_reference).
* Target (quad_attitude.autopilot): on the vision source the reference with the low-passed
  vision - autopilot difference folded in, so that the vehicle holds the *vision* attitude;
  on the IMU source (requested by ch 5, or because vision is stale or disagrees) the reference
  itself: the autopilot flies on its own attitude, as in STABILIZE. When vision is requested
  but stale or disagreeing, ``on_vision_loss`` 'stabilize' (default) sends no targets, so
  bridge_node's setpoint_fallback_mode puts the autopilot in STABILIZE until vision is good
  again; 'imu' keeps sending the uncorrected reference. Thrust from the throttle
  stick (ArduPilot's climb-rate convention, 0.5 = hold); 0 while the supervisor has the motors
  stopped (throttle low, RC lost for failsafe_disarm_s). Nothing is sent before the first
  autopilot attitude, nor while RC channel 6 (the thesis's vision-computer shutdown) is high:
  bridge_node's setpoints then stop (setpoint_timeout), and with its setpoint_fallback_mode
  STABILIZE the autopilot goes back to the pilot on its own attitude until targets come again.
* ``/controller/status``: the same message as controller_node's, reference and error
  (reference - attitude in use).

Parameters: quad_attitude.parameters.AUTOPILOT_NODE.
"""
import sys

from geometry_msgs.msg import PoseStamped, QuaternionStamped
from quad_common import rotations as rot
from quad_common.contract import RC_SHUTDOWN, switch_high
from quad_common.node import declare, reliable, run, sensor_data, stamp_to_s, WarnOnce
from quad_interfaces.msg import ControllerStatus, RcChannels
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float32

from . import autopilot as ap
from . import controller as ctl
from . import conversions as cv
from .events import log
from .parameters import autopilot_config, AUTOPILOT_NODE
from .supervisor import rc_problem, Stamped, Supervisor, VISION


class AutopilotNode(Node):

    def __init__(self):
        super().__init__('autopilot_node')
        values = declare(self, AUTOPILOT_NODE)
        self.params, sup_config, ap_config, problems = autopilot_config(values)
        for text in problems:
            self.get_logger().error(text)
        self.sup = Supervisor(sup_config)
        self.cfg = ap_config
        self.history = ap.AttitudeHistory()
        self.correction = ap.VisionCorrection(ap_config)
        self.warn_once = WarnOnce(self.get_logger())
        self.att_ap = self.att_vision = self.rc = None      # Stamped
        self.yaw_ref = None
        self.shutdown = False        # RC channel 6 high: no targets
        self.stop_on_loss = values['on_vision_loss'] != 'imu'
        self.held_off = False        # no targets because of a vision loss
        self.status_key = None
        self.pub_target = self.create_publisher(QuaternionStamped, values['target_topic'], 10)
        self.pub_thrust = self.create_publisher(Float32, values['thrust_topic'], 10)
        self.pub_status = self.create_publisher(ControllerStatus, '/controller/status',
                                                reliable(1, latched=True))
        self.status_period = 1.0 / values['status_rate_hz']
        self.last_status_t = None
        self.create_subscription(RcChannels, '/rc/in', self.on_rc, reliable(10))
        self.create_subscription(PoseStamped, '/vslam/pose', self.on_pose, reliable(10))
        self.create_subscription(Imu, '/mavlink/attitude', self.on_attitude, sensor_data(100))

    def on_rc(self, msg):
        ch = list(msg.channels_us)
        problem = rc_problem(ch)
        if problem:
            self.warn_once(*problem)
            return
        self.rc = Stamped(stamp_to_s(msg.header.stamp), ch)

    def on_pose(self, msg):
        try:
            att = cv.quat_to_euler(msg.pose.orientation)
        except ValueError as exc:
            self.warn_once('pose:quat', f'/vslam/pose: {exc}; message dropped')
            return
        t = stamp_to_s(msg.header.stamp)
        self.att_vision = Stamped(t, att)
        q_ap = self.history.at(t, self.cfg.max_pair_gap)
        if q_ap is not None and not self.correction.update(t, rot.from_euler_rpy(*att), q_ap):
            self.warn_once('pose:far', f'vision and autopilot attitude differ by more than '
                           f'{self.cfg.max_correction_deg} deg; not folded into the target')

    def on_attitude(self, msg):
        try:
            att = cv.quat_to_euler(msg.orientation)
        except ValueError as exc:
            self.warn_once('att:quat', f'/mavlink/attitude: {exc}; message dropped')
            return
        t = stamp_to_s(msg.header.stamp)
        self.att_ap = Stamped(t, att)
        self.history.add(t, rot.from_euler_rpy(*att))
        self.step(msg.header.stamp, t)

    def step(self, stamp, t):
        d = self.sup.step(t, self.rc, self.att_ap, self.att_vision, True)
        log(d.events, self.get_logger(), self.warn_once)
        shutdown = self.rc is not None and switch_high(self.rc.value, RC_SHUTDOWN)
        if shutdown != self.shutdown:
            self.shutdown = shutdown
            if shutdown:
                self.get_logger().warning('RC channel 6 high (vision computer shutdown): no '
                                          'attitude targets until it is low again')
            else:
                self.get_logger().info('RC channel 6 low: attitude targets again')
        if self.yaw_ref is None:
            self.yaw_ref = self.att_ap.value[2]
        if d.sticks is not None:
            ref = ctl.rc_reference(d.sticks, self.yaw_ref, d.dt, self.params)
        else:
            ref = (0.0, 0.0, self.yaw_ref)
        self.yaw_ref = ref[2]
        lost = self.stop_on_loss and d.source_requested == VISION and d.source_active != VISION
        if lost != self.held_off:
            self.held_off = lost
            if lost:
                self.get_logger().warning('vision lost or disagreeing: no attitude targets (the '
                                          'autopilot falls back) until it is good again')
            else:
                self.get_logger().info('vision good again: attitude targets again')
        vision = d.source_active == VISION and self.correction.delta is not None
        q = ap.attitude_target(ref, self.correction.delta if vision else None)
        thrust = ap.thrust_target(d.throttle_us) if d.armed else 0.0
        target = QuaternionStamped()
        target.header.stamp = stamp
        target.header.frame_id = 'map'
        x, y, z, w = rot.to_xyzw(q)
        target.quaternion.x, target.quaternion.y = float(x), float(y)
        target.quaternion.z, target.quaternion.w = float(z), float(w)
        if not (shutdown or lost):
            self.pub_target.publish(target)
            self.pub_thrust.publish(Float32(data=float(thrust)))
        used = d.attitude if d.attitude is not None else self.att_ap.value
        error = tuple(ctl.wrap_pi(r - a) for r, a in zip(ref, used))
        key = (d.source_requested, d.source_active, d.vision_stale, d.rc_failsafe, d.armed,
               shutdown, lost)
        if (key != self.status_key or self.last_status_t is None
                or t - self.last_status_t >= self.status_period or t < self.last_status_t):
            self.status_key, self.last_status_t = key, t
            self.pub_status.publish(cv.controller_status_msg(
                stamp, d.source_requested, d.source_active, d.vision_stale, d.rc_failsafe,
                d.armed and not (shutdown or lost), ref, error))


def main(args=None):
    return run('autopilot_node', AutopilotNode, args)


if __name__ == '__main__':
    sys.exit(main())
