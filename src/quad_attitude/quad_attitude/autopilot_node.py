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
from quad_common.events import log
from quad_common.node import declare, reliable, run, sensor_data, stamp_to_s, WarnOnce
from quad_interfaces.msg import ControllerStatus, RcChannels
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float32

from . import autopilot as ap
from . import conversions as cv
from .parameters import autopilot_config, AUTOPILOT_NODE
from .supervisor import rc_problem, Stamped


class AutopilotNode(Node):

    def __init__(self):
        super().__init__('autopilot_node')
        values = declare(self, AUTOPILOT_NODE)
        params, sup_config, ap_config, problems = autopilot_config(values)
        for text in problems:
            self.get_logger().error(text)
        self.loop = ap.AutopilotLoop(sup_config, params, ap_config)
        self.warn_once = WarnOnce(self.get_logger())
        self.status_key = self.last_status_t = None
        self.status_period = 1.0 / values['status_rate_hz']
        self.pub_target = self.create_publisher(QuaternionStamped, values['target_topic'], 10)
        self.pub_thrust = self.create_publisher(Float32, values['thrust_topic'], 10)
        self.pub_status = self.create_publisher(ControllerStatus, '/controller/status',
                                                reliable(1, latched=True))
        self.create_subscription(RcChannels, '/rc/in', self.on_rc, reliable(10))
        self.create_subscription(PoseStamped, '/vslam/pose', self.on_pose, reliable(10))
        self.create_subscription(Imu, '/mavlink/attitude', self.on_attitude, sensor_data(100))

    def _attitude(self, topic, q, stamp):
        try:
            return Stamped(stamp_to_s(stamp), cv.quat_to_euler(q))
        except ValueError as exc:
            self.warn_once(topic, f'{topic}: {exc}; message dropped')
            return None

    def on_rc(self, msg):
        ch = list(msg.channels_us)
        problem = rc_problem(ch)
        if problem:
            self.warn_once(*problem)
            return
        self.loop.rc = Stamped(stamp_to_s(msg.header.stamp), ch)

    def on_pose(self, msg):
        att = self._attitude('/vslam/pose', msg.pose.orientation, msg.header.stamp)
        if att is not None:
            log([e for e in (self.loop.on_vision(att),) if e], self.get_logger(),
                self.warn_once)

    def on_attitude(self, msg):
        att = self._attitude('/mavlink/attitude', msg.orientation, msg.header.stamp)
        if att is None:
            return
        s = self.loop.step(att)
        log(s.events, self.get_logger(), self.warn_once)
        if s.target is not None:
            target = QuaternionStamped()
            target.header.stamp, target.header.frame_id = msg.header.stamp, 'map'
            x, y, z, w = rot.to_xyzw(s.target)
            target.quaternion.x, target.quaternion.y = float(x), float(y)
            target.quaternion.z, target.quaternion.w = float(z), float(w)
            self.pub_target.publish(target)
            self.pub_thrust.publish(Float32(data=float(s.thrust)))
        d = s.decision
        key = (d.source_requested, d.source_active, d.vision_stale, d.rc_failsafe, d.armed,
               s.held)
        t = att.t
        if (key != self.status_key or self.last_status_t is None
                or not 0.0 <= t - self.last_status_t < self.status_period):
            self.status_key, self.last_status_t = key, t
            self.pub_status.publish(cv.controller_status_msg(
                msg.header.stamp, d.source_requested, d.source_active, d.vision_stale,
                d.rc_failsafe, d.armed and not s.held, s.reference, s.error))


def main(args=None):
    return run('autopilot_node', AutopilotNode, args)


if __name__ == '__main__':
    sys.exit(main())
