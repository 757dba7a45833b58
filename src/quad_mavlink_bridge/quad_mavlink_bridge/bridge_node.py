"""bridge_node: ROS 2 <-> ArduPilot over MAVLink (serial/XBee, UDP or TCP), plus a ground link.

Autopilot -> ROS (published from the MAVLink reader thread, right after parsing):
  RAW_IMU or SCALED_IMU -> /imu/data_raw, /imu/mag;  SCALED_PRESSURE -> /baro;
  RC_CHANNELS -> /rc/in;  ATTITUDE -> /mavlink/attitude;
  SERVO_OUTPUT_RAW -> /mavlink/servo_output (contract rotor order);  STATUSTEXT -> ROS log;
  link state -> /mavlink/status (transient local; on every change and at 1 Hz).
ROS -> autopilot:
  /vslam/pose (or /vslam/pose_cov while it is published) -> VISION_POSITION_ESTIMATE or
  ATT_POS_MOCAP, reset counter from /vslam/status.reset_count;
  optional ~/rc_override -> RC_CHANNELS_OVERRIDE (sent as system gcs_system_id: ArduPilot
  takes overrides only from SYSID_MYGCS), ~/attitude_target + ~/thrust_target ->
  SET_ATTITUDE_TARGET (both off by default, stopped at once when stale);
  ~/arm (std_srvs/SetBool) and ~/set_mode (std_srvs/Trigger, mode from parameter 'mode').
"""
import math
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, QuaternionStamped
from quad_common import events
from quad_common.node import (declare, reliable, run, s_to_stamp, SENSOR_DATA, stamp_to_s,
                              WarnOnce)
from quad_interfaces.msg import LinkStatus, MotorCommand, RcChannels, VslamStatus
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
from std_msgs.msg import Float32
from std_srvs.srv import SetBool, Trigger

from . import conversions as cv
from .link import LinkConfig, load_signing_key, MavLink, mavlink, STREAM_IDS
from .parameters import BRIDGE_NODE, IMU_MESSAGES, problems
from .setpoints import SetpointGate


class BridgeNode(Node):

    def __init__(self):
        super().__init__('bridge_node')
        p = self.p = declare(self, BRIDGE_NODE)
        for name, reason in problems(p):
            raise InvalidParameterValueException(name, p[name], reason)
        self._warn_once = WarnOnce(self.get_logger())
        self._status_lock = threading.Lock()
        self._ack_cond = threading.Condition()
        self._acks = {}  # command -> (result, monotonic time)
        self._reset_count = 0
        self._pose_cov_seen = None  # monotonic time of the last /vslam/pose_cov
        self._last_vision_sent = None
        self.vision_sent = 0
        self._origin_confirmed = False
        self.setpoints = SetpointGate(p['setpoint_timeout'], p['mode'],
                                      p['setpoint_fallback_mode'])

        self.pub_imu = self.create_publisher(Imu, '/imu/data_raw', SENSOR_DATA)
        self.pub_mag = self.create_publisher(MagneticField, '/imu/mag', SENSOR_DATA)
        self.pub_baro = self.create_publisher(FluidPressure, '/baro', SENSOR_DATA)
        self.pub_rc = self.create_publisher(RcChannels, '/rc/in', reliable(10))
        self.pub_att = self.create_publisher(Imu, '/mavlink/attitude', SENSOR_DATA)
        self.pub_servo = self.create_publisher(MotorCommand, '/mavlink/servo_output',
                                               SENSOR_DATA)
        self.pub_status = self.create_publisher(LinkStatus, '/mavlink/status',
                                                reliable(1, latched=True))

        self.create_subscription(PoseStamped, '/vslam/pose', self._on_pose, 10)
        self.create_subscription(PoseWithCovarianceStamped, '/vslam/pose_cov',
                                 self._on_pose_cov, 10)
        self.create_subscription(VslamStatus, '/vslam/status', self._on_vslam_status, 10)
        if p['rc_override_enabled']:
            self.create_subscription(RcChannels, '~/rc_override', self._on_rc_override, 10)
        if p['attitude_target_enabled']:
            self.create_subscription(QuaternionStamped, '~/attitude_target',
                                     self._on_att_target, 10)
            self.create_subscription(Float32, '~/thrust_target', self._on_thrust, 10)

        services = ReentrantCallbackGroup()
        self.create_service(SetBool, '~/arm', self._srv_arm, callback_group=services)
        self.create_service(Trigger, '~/set_mode', self._srv_set_mode, callback_group=services)

        self._handlers = {
            'HEARTBEAT': lambda m, t: None,
            'ATTITUDE': self._on_attitude,
            IMU_MESSAGES[p['imu_message']]: self._on_imu,
            'SCALED_PRESSURE': self._on_pressure,
            'RC_CHANNELS': self._on_rc,
            'SERVO_OUTPUT_RAW': self._on_servo,
            'STATUSTEXT': self._on_statustext,
            'COMMAND_ACK': self._on_ack,
            'GLOBAL_POSITION_INT': self._on_global_position,
            'GPS_GLOBAL_ORIGIN': self._on_gps_origin,
        }
        self.link = MavLink(self._link_config(p), on_message=self._on_mavlink,
                            on_event=self._on_link_event, ros_clock=self._now, logger=self._log)
        timers = MutuallyExclusiveCallbackGroup()
        self.create_timer(p['status_period'], self._publish_status, callback_group=timers)
        if p['rc_override_enabled'] or p['attitude_target_enabled']:
            self.create_timer(1.0 / p['setpoint_rate'], self._send_setpoints,
                              callback_group=timers)
        if p['gps_origin_enabled']:
            self.create_timer(p['gps_origin_period'], self._send_origin, callback_group=timers)
        self.link.start()
        self._publish_status()
        self.get_logger().info(
            f'bridge on {p["connection_url"]} (baud {p["baud"]}), ground link '
            f'{p["ground_url"] or "off"}, vision out {p["vision_message"]}, signing '
            f'{"on" if self.link.cfg.signing_key else "off"}')

    def _link_config(self, p):
        rates = {
            STREAM_IDS['ATTITUDE']: p['rate_attitude'],
            STREAM_IDS[IMU_MESSAGES[p['imu_message']]]: p['rate_imu'],
            STREAM_IDS['SCALED_PRESSURE']: p['rate_scaled_pressure'],
            STREAM_IDS['RC_CHANNELS']: p['rate_rc_channels'],
            STREAM_IDS['SERVO_OUTPUT_RAW']: p['rate_servo_output_raw'],
        }
        if p['gps_origin_enabled']:
            rates[STREAM_IDS['GLOBAL_POSITION_INT']] = 2.0
        rates = {k: v for k, v in rates.items() if v != 0.0}
        key = None
        if p['signing_key_file']:
            try:
                key = load_signing_key(p['signing_key_file'])  # never logged
            except ValueError as e:
                raise InvalidParameterValueException('signing_key_file',
                                                     p['signing_key_file'], str(e)) from e
        return LinkConfig(
            url=p['connection_url'], baud=p['baud'], target_system=p['target_system'],
            target_component=p['target_component'], source_system=p['source_system'],
            source_component=p['source_component'], gcs_system_id=p['gcs_system_id'],
            heartbeat_timeout=p['heartbeat_timeout'],
            reconnect_max=p['reconnect_max'], stream_rates=rates,
            stream_retry=p['stream_retry'], signing_key=key,
            signing_link_id=p['signing_link_id'], ground_url=p['ground_url'],
            ground_baud=p['ground_baud'],
            forward_ground_to_autopilot=p['forward_ground_to_autopilot'])

    # -- helpers -----------------------------------------------------------------------------
    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _log(self, level, text):
        # One call site per severity: rclpy loggers refuse a severity change at a call site.
        log = self.get_logger()
        if level == 'debug':
            log.debug(text)
        elif level == 'warn':
            log.warning(text)
        elif level == 'error':
            log.error(text)
        elif level == 'fatal':
            log.fatal(text)
        else:
            log.info(text)

    # -- autopilot -> ROS (reader thread) -------------------------------------------------------
    def _on_mavlink(self, msg, stamp):
        h = self._handlers.get(msg.get_type())
        if h is None or not self.context.ok():
            return
        try:
            h(msg, stamp)
        except (ValueError, TypeError, OverflowError) as e:
            self._warn_once(('bad', msg.get_type()),
                            f'dropping {msg.get_type()} that cannot be converted: {e}')
        except RCLError:
            if self.context.ok():  # not just a shutdown race
                raise

    def _on_link_event(self, kind, detail):
        if not self.context.ok():
            return
        if kind in ('connected', 'disconnected', 'changed', 'open', 'closed', 'reboot'):
            self._publish_status()
        if kind in ('disconnected', 'closed'):
            self._stop_setpoints('link lost')

    def _on_attitude(self, m, t):
        q, rate = cv.attitude_to_enu_flu(m.roll, m.pitch, m.yaw,
                                         (m.rollspeed, m.pitchspeed, m.yawspeed))
        self.pub_att.publish(cv.fill_imu(Imu(), s_to_stamp(t), self.p['frame_id'], None, rate,
                                         0.0, self.p['gyro_variance'], orientation_xyzw=q))

    def _on_imu(self, m, t):
        acc, gyro, mag = cv.imu_scaled_to_flu((m.xacc, m.yacc, m.zacc),
                                              (m.xgyro, m.ygyro, m.zgyro),
                                              (m.xmag, m.ymag, m.zmag))
        stamp = s_to_stamp(t)
        self.pub_imu.publish(cv.fill_imu(Imu(), stamp, self.p['frame_id'], acc, gyro,
                                         self.p['accel_variance'], self.p['gyro_variance']))
        self.pub_mag.publish(cv.fill_magnetic_field(MagneticField(), stamp, self.p['frame_id'],
                                                    mag, self.p['mag_variance']))

    def _on_pressure(self, m, t):
        msg = FluidPressure()
        msg.fluid_pressure = cv.pressure_to_pa(m.press_abs)
        msg.header.stamp = s_to_stamp(t)
        msg.header.frame_id = self.p['frame_id']
        msg.variance = self.p['baro_variance']
        self.pub_baro.publish(msg)

    def _on_rc(self, m, t):
        raw = [getattr(m, f'chan{i}_raw') for i in range(1, 19)]
        msg = RcChannels()
        msg.header.stamp = s_to_stamp(t)
        msg.channels_us = cv.rc_channels_list(raw, m.chancount)
        msg.rssi = int(m.rssi)
        self.pub_rc.publish(msg)

    def _on_servo(self, m, t):
        servos = [getattr(m, f'servo{i}_raw') for i in range(1, 9)]
        msg = MotorCommand()
        msg.header.stamp = s_to_stamp(t)
        msg.header.frame_id = self.p['frame_id']
        msg.pwm_us = cv.servo_to_rotors(servos, self.p['servo_to_rotor'])
        msg.armed = self.link.state().armed
        self.pub_servo.publish(msg)

    def _on_statustext(self, m, t):
        self._log(*cv.statustext_log(m.severity, m.text))

    def _on_ack(self, m, t):
        with self._ack_cond:
            self._acks[m.command] = (m.result, time.monotonic())
            self._ack_cond.notify_all()

    def _origin_matches(self, lat_e7, lon_e7, tol_deg):
        return (abs(lat_e7 * 1e-7 - self.p['gps_origin_lat']) < tol_deg
                and abs(lon_e7 * 1e-7 - self.p['gps_origin_lon']) < tol_deg)

    def _on_global_position(self, m, t):
        if (self.p['gps_origin_enabled'] and not self._origin_confirmed
                and (m.lat != 0 or m.lon != 0) and self._origin_matches(m.lat, m.lon, 0.01)):
            self._origin_confirmed = True
            self.get_logger().info('EKF origin confirmed by GLOBAL_POSITION_INT')

    def _on_gps_origin(self, m, t):
        if self.p['gps_origin_enabled'] and self._origin_matches(m.latitude, m.longitude, 1e-5):
            if not self._origin_confirmed:
                self.get_logger().info('EKF origin confirmed by GPS_GLOBAL_ORIGIN')
            self._origin_confirmed = True

    # -- status ------------------------------------------------------------------------------
    def _publish_status(self):
        st = self.link.state()
        msg = cv.fill_link_status(LinkStatus(), self.get_clock().now().to_msg(), st,
                                  time.monotonic())
        with self._status_lock:
            try:
                self.pub_status.publish(msg)
            except RCLError:
                if self.context.ok():
                    raise
                return
        if st.foreign:
            self._warn_once('foreign', 'ignoring messages from system ids other than the '
                            f'autopilot ({self.link.system_id})')
        if st.unknown:
            self._warn_once('unknown', 'dropping MAVLink frames with unknown message ids')
        if st.rejected_signature:
            self._warn_once('signature', 'dropping unsigned / wrongly signed MAVLink frames')

    # -- ROS -> autopilot ----------------------------------------------------------------------
    def _on_vslam_status(self, msg):
        self._reset_count = int(msg.reset_count)

    def _on_pose(self, msg):
        if self._pose_cov_seen is not None and time.monotonic() - self._pose_cov_seen < 1.0:
            return  # /vslam/pose_cov carries the same pose with its covariance
        self._send_vision(msg.header.stamp, msg.pose, None)

    def _on_pose_cov(self, msg):
        self._pose_cov_seen = time.monotonic()
        self._send_vision(msg.header.stamp, msg.pose.pose, msg.pose.covariance)

    def _send_vision(self, stamp, pose, cov):
        if not self.p['vision_enabled'] or not self.link.state().connected:
            return
        now = time.monotonic()
        cap = self.p['vision_max_rate']
        if cap > 0 and self._last_vision_sent is not None and \
                now - self._last_vision_sent < 1.0 / cap:
            return
        p, o = pose.position, pose.orientation
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        if not all(math.isfinite(v) for v in vals):
            self._warn_once('pose_nan', 'dropping /vslam/pose with non-finite values')
            return
        try:
            pos, rpy, q, cov21 = cv.pose_to_vision((p.x, p.y, p.z), (o.x, o.y, o.z, o.w),
                                                   None if cov is None else list(cov))
        except ValueError as e:
            self._warn_once('pose_bad', f'dropping /vslam/pose: {e}')
            return
        t = stamp_to_s(stamp)
        boot = self.link.to_boot(t)
        usec = int(max(0.0, (boot if boot is not None else t)) * 1e6)
        if self.p['vision_message'] == 'vision_position_estimate':
            ok = self.link.send('vision_position_estimate', usec, *pos, *rpy,
                                covariance=cov21, reset_counter=self._reset_count & 0xFF)
        else:
            ok = self.link.send('att_pos_mocap', usec, [float(v) for v in q], *pos,
                                covariance=cov21)
        if ok:
            self._last_vision_sent = now
            self.vision_sent += 1

    def _on_rc_override(self, msg):
        self.setpoints.set_rc_override(msg, time.monotonic())

    def _on_att_target(self, msg):
        self.setpoints.set_attitude_target(msg, time.monotonic())

    def _on_thrust(self, msg):
        self.setpoints.set_thrust(msg.data, time.monotonic())

    def _release_rc(self, why):
        if why is not None:
            self.link.send_as_gcs('rc_channels_override', self.link.system_id or 0,
                                  self.p['target_component'], *([0] * 8), *([0] * 10))
            self.get_logger().warning(f'RC override released ({why})')

    def _stop_setpoints(self, why):
        self._release_rc(self.setpoints.release(why))

    def _send_setpoints(self):
        tick = self.setpoints.tick(time.monotonic(), self.link.state().connected,
                                   self._request_mode, self.p['rc_override_enabled'],
                                   self.p['attitude_target_enabled'])
        if tick.rc_override is not None:
            vals = cv.rc_override_values(tick.rc_override.channels_us)
            self.link.send_as_gcs('rc_channels_override', self.link.system_id or 0,
                                  self.p['target_component'], *vals)
        self._release_rc(tick.rc_release)
        events.log(tick.events, self.get_logger(), self._warn_once)
        if tick.target is not None:
            target, thrust = tick.target
            o = target.quaternion
            try:
                q = cv.quat_enu_flu_to_ned_frd((o.x, o.y, o.z, o.w))
            except ValueError:
                self._warn_once('att_bad', 'dropping ~/attitude_target with a bad quaternion')
                return
            boot = self.link.to_boot(self._now()) or 0.0
            ignore_rates = 0b00000111
            self.link.send('set_attitude_target', int(boot * 1e3) & 0xFFFFFFFF,
                           self.link.system_id or 0, self.p['target_component'],
                           ignore_rates, [float(v) for v in q], 0.0, 0.0, 0.0, thrust)

    def _set_mode_args(self, mode):
        """COMMAND_LONG arguments of DO_SET_MODE to `mode` (a name), None if unknown."""
        mapping = self.link.mode_mapping()
        if mode not in mapping:
            return None
        return (mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                float(mapping[mode]))

    def _request_mode(self, mode):
        """DO_SET_MODE without waiting for the answer (timer thread); False if unknown."""
        args = self._set_mode_args(mode)
        if args is None:
            self._warn_once(('mode', mode), f'unknown mode {mode!r} for this vehicle')
            return False
        return bool(self.link.command_long(*args))

    def _send_origin(self):
        if self._origin_confirmed or not self.link.state().connected:
            return
        boot = self.link.to_boot(self._now()) or 0.0
        self.link.send('set_gps_global_origin', self.link.system_id or 0,
                       int(round(self.p['gps_origin_lat'] * 1e7)),
                       int(round(self.p['gps_origin_lon'] * 1e7)),
                       int(round(self.p['gps_origin_alt'] * 1e3)), int(boot * 1e6))

    # -- services ------------------------------------------------------------------------------
    def _command(self, command, *params):
        if not self.link.state().connected:
            return False, 'autopilot not connected'
        sent_at = time.monotonic()
        if not self.link.command_long(command, *params):
            return False, 'link not open'
        deadline = sent_at + self.p['command_timeout']
        with self._ack_cond:
            while True:
                ack = self._acks.get(command)
                if ack is not None and ack[1] >= sent_at:
                    ok = ack[0] == mavlink.MAV_RESULT_ACCEPTED
                    name = mavlink.enums['MAV_RESULT'][ack[0]].name if ack[0] in \
                        mavlink.enums['MAV_RESULT'] else str(ack[0])
                    return ok, name
                left = deadline - time.monotonic()
                if left <= 0:
                    return False, 'no COMMAND_ACK'
                self._ack_cond.wait(left)

    def _srv_arm(self, req, resp):
        self.get_logger().info(f'{"arm" if req.data else "disarm"} requested by service')
        resp.success, resp.message = self._command(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if req.data else 0.0)
        return resp

    def _srv_set_mode(self, req, resp):
        mode = self.get_parameter('mode').value.upper()
        args = self._set_mode_args(mode)
        if args is None:
            resp.success = False
            resp.message = f'unknown mode {mode!r} for this vehicle'
            return resp
        self.get_logger().info(f'mode {mode} requested by service')
        resp.success, resp.message = self._command(*args)
        return resp

    def destroy_node(self):
        self.link.stop()
        return super().destroy_node()


def _spin(node):
    # Services wait for COMMAND_ACK while the timers and subscriptions go on.
    rclpy.spin(node, executor=MultiThreadedExecutor(num_threads=2))


def main(args=None):
    # The MAVLink reader thread must get the GIL soon after select() returns: a short switch
    # interval (default 5 ms) keeps the added latency of the 200 Hz streams low.
    sys.setswitchinterval(0.0005)
    return run('bridge_node', BridgeNode, args, spin=_spin)


if __name__ == '__main__':
    sys.exit(main())
