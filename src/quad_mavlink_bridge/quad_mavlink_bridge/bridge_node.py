"""bridge_node: ROS 2 <-> ArduPilot over MAVLink (serial/XBee, UDP or TCP), plus a ground link.

Autopilot -> ROS (published from the MAVLink reader thread, right after parsing):
  RAW_IMU or SCALED_IMU -> /imu/data_raw, /imu/mag;  SCALED_PRESSURE -> /baro;
  RC_CHANNELS -> /rc/in;  ATTITUDE -> /mavlink/attitude;
  SERVO_OUTPUT_RAW -> /mavlink/servo_output (contract rotor order);  STATUSTEXT -> ROS log;
  link state -> /mavlink/status (transient local; on every change and at 1 Hz).
ROS -> autopilot:
  /vslam/pose (or /vslam/pose_cov while it is published) -> VISION_POSITION_ESTIMATE or
  ATT_POS_MOCAP, reset counter from /vslam/status.reset_count;
  optional ~/rc_override -> RC_CHANNELS_OVERRIDE, ~/attitude_target + ~/thrust_target ->
  SET_ATTITUDE_TARGET (both off by default, stopped at once when stale);
  ~/arm (std_srvs/SetBool) and ~/set_mode (std_srvs/Trigger, mode from parameter 'mode').
"""
import math
import re
import sys
import threading
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, QuaternionStamped
from quad_interfaces.msg import LinkStatus, MotorCommand, RcChannels, VslamStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
from std_msgs.msg import Float32
from std_srvs.srv import SetBool, Trigger

from . import conversions as cv
from .link import LinkConfig, load_signing_key, MavLink, mavlink, STREAM_IDS

VISION_MESSAGES = ('vision_position_estimate', 'att_pos_mocap')
IMU_MESSAGES = {'raw_imu': 'RAW_IMU', 'scaled_imu': 'SCALED_IMU'}


def _stamp(t):
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(999_999_999, int(round((t - sec) * 1e9))))


def _to_sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _desc(text, lo=None, hi=None, integer=False):
    d = ParameterDescriptor(description=text)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
    return d


class BridgeNode(Node):

    def __init__(self):
        super().__init__('bridge_node')
        p = self._declare_parameters()
        self._warned = set()
        self._status_lock = threading.Lock()
        self._ack_cond = threading.Condition()
        self._acks = {}  # command -> (result, monotonic time)
        self._reset_count = 0
        self._pose_cov_seen = None  # monotonic time of the last /vslam/pose_cov
        self._last_vision_sent = None
        self.vision_sent = 0
        self._origin_confirmed = False
        self._rc_override = None  # (RcChannels, rx monotonic)
        self._rc_override_active = False
        self._att_target = None  # (QuaternionStamped, rx monotonic)
        self._thrust = None  # (float, rx monotonic)

        self.pub_imu = self.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
        self.pub_mag = self.create_publisher(MagneticField, '/imu/mag', qos_profile_sensor_data)
        self.pub_baro = self.create_publisher(FluidPressure, '/baro', qos_profile_sensor_data)
        self.pub_rc = self.create_publisher(RcChannels, '/rc/in', 10)
        self.pub_att = self.create_publisher(Imu, '/mavlink/attitude', qos_profile_sensor_data)
        self.pub_servo = self.create_publisher(MotorCommand, '/mavlink/servo_output',
                                               qos_profile_sensor_data)
        status_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_status = self.create_publisher(LinkStatus, '/mavlink/status', status_qos)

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

    # -- parameters --------------------------------------------------------------------------
    def _declare_parameters(self):
        specs = [
            ('connection_url', 'udpin:0.0.0.0:14550',
             _desc('pymavlink connection: /dev/ttyUSB0 (serial/XBee), udpin:host:port, '
                   'udpout:host:port, tcp:host:port')),
            ('baud', 57600, _desc('serial baud rate [bit/s]', 1200, 3000000, True)),
            ('target_system', 1, _desc('autopilot system id; 0 = first autopilot heartbeat',
                                       0, 255, True)),
            ('target_component', 1, _desc('autopilot component id', 0, 255, True)),
            ('source_system', 0, _desc("our system id; 0 = the autopilot's", 0, 255, True)),
            ('source_component', int(mavlink.MAV_COMP_ID_ONBOARD_COMPUTER),
             _desc('our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)', 1, 255, True)),
            ('heartbeat_timeout', 3.0, _desc('watchdog timeout [s]', 0.5, 60.0)),
            ('reconnect_max', 4.0, _desc('reconnect back-off cap [s]', 0.1, 60.0)),
            ('imu_message', 'raw_imu', _desc('IMU source message: raw_imu | scaled_imu')),
            ('rate_attitude', 100.0, _desc('ATTITUDE rate [Hz]; 0 = leave as is, <0 = stop',
                                           -1.0, 1000.0)),
            ('rate_imu', 200.0, _desc('RAW_IMU / SCALED_IMU rate [Hz]', -1.0, 1000.0)),
            ('rate_scaled_pressure', 20.0, _desc('SCALED_PRESSURE rate [Hz]', -1.0, 1000.0)),
            ('rate_rc_channels', 20.0, _desc('RC_CHANNELS rate [Hz]', -1.0, 1000.0)),
            ('rate_servo_output_raw', 20.0, _desc('SERVO_OUTPUT_RAW rate [Hz]', -1.0, 1000.0)),
            ('stream_retry', 1.0, _desc('re-send a stream request until it arrives [s]',
                                        0.1, 60.0)),
            ('signing_key_file', '', _desc('file with the 32-byte MAVLink 2 signing key '
                                           '(raw or hex); empty = no signing')),
            ('signing_link_id', 0, _desc('MAVLink 2 signing link id', 0, 255, True)),
            ('ground_url', '', _desc('ground link connection (XBee / UDP to a GCS); '
                                     'empty = none')),
            ('ground_baud', 57600, _desc('ground link serial baud [bit/s]', 1200, 3000000,
                                         True)),
            ('forward_ground_to_autopilot', False,
             _desc('forward messages from the ground link to the autopilot')),
            ('vision_enabled', True, _desc('send /vslam/pose to the autopilot')),
            ('vision_message', 'vision_position_estimate',
             _desc('vision_position_estimate (roll/pitch/yaw) | att_pos_mocap (quaternion)')),
            ('vision_max_rate', 0.0, _desc('cap on vision messages sent [Hz]; 0 = every pose',
                                           0.0, 1000.0)),
            ('gps_origin_enabled', False, _desc('send SET_GPS_GLOBAL_ORIGIN until confirmed')),
            ('gps_origin_lat', 0.0, _desc('EKF origin latitude [deg]', -90.0, 90.0)),
            ('gps_origin_lon', 0.0, _desc('EKF origin longitude [deg]', -180.0, 180.0)),
            ('gps_origin_alt', 0.0, _desc('EKF origin altitude AMSL [m]', -1000.0, 10000.0)),
            ('gps_origin_period', 1.0, _desc('resend period of the origin [s]', 0.1, 60.0)),
            ('rc_override_enabled', False, _desc('send ~/rc_override as RC_CHANNELS_OVERRIDE')),
            ('attitude_target_enabled', False,
             _desc('send ~/attitude_target + ~/thrust_target as SET_ATTITUDE_TARGET')),
            ('setpoint_timeout', 0.3, _desc('setpoints older than this stop at once [s]',
                                            0.02, 5.0)),
            ('setpoint_rate', 20.0, _desc('setpoint send rate [Hz]', 1.0, 200.0)),
            ('mode', 'STABILIZE', _desc('flight mode that ~/set_mode requests')),
            ('command_timeout', 1.5, _desc('wait for COMMAND_ACK [s]', 0.1, 10.0)),
            ('servo_to_rotor', list(cv.ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR),
             _desc('servo output number driving rotors 1 front, 2 right, 3 rear, 4 left '
                   '(ArduCopter + frame: 3, 1, 4, 2)')),
            ('accel_variance', 0.01, _desc('accelerometer variance [(m/s^2)^2]', 0.0, 100.0)),
            ('gyro_variance', 1e-5, _desc('gyro variance [(rad/s)^2]', 0.0, 100.0)),
            ('mag_variance', 1e-12, _desc('magnetometer variance [T^2]', 0.0, 1.0)),
            ('baro_variance', 4.0, _desc('barometer variance [Pa^2]', 0.0, 1e6)),
            ('frame_id', 'base_link', _desc('frame of the body-frame topics')),
            ('status_period', 1.0, _desc('LinkStatus period [s]', 0.05, 60.0)),
        ]
        p = {}
        for name, default, desc in specs:
            p[name] = self.declare_parameter(name, default, desc).value
        if p['vision_message'] not in VISION_MESSAGES:
            raise ValueError(f'vision_message must be one of {VISION_MESSAGES}')
        if p['imu_message'] not in IMU_MESSAGES:
            raise ValueError(f'imu_message must be one of {tuple(IMU_MESSAGES)}')
        rotor = list(p['servo_to_rotor'])
        if sorted(rotor) != sorted(set(rotor)) or len(rotor) != 4 or min(rotor) < 1:
            raise ValueError('servo_to_rotor must be 4 distinct servo numbers >= 1')
        self.p = p
        return p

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
            key = load_signing_key(p['signing_key_file'])  # never logged
        return LinkConfig(
            url=p['connection_url'], baud=p['baud'], target_system=p['target_system'],
            target_component=p['target_component'], source_system=p['source_system'],
            source_component=p['source_component'], heartbeat_timeout=p['heartbeat_timeout'],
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
        else:
            log.info(text)

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text + ' (reported once)')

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
        vals = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError('non-finite ATTITUDE field')
        q = cv.attitude_euler_to_enu_flu(m.roll, m.pitch, m.yaw)
        rate = cv.frd_to_flu((m.rollspeed, m.pitchspeed, m.yawspeed))
        msg = cv.fill_imu(Imu(), _stamp(t), self.p['frame_id'], None, rate, 0.0,
                          self.p['gyro_variance'], orientation_xyzw=q)
        self.pub_att.publish(msg)

    def _on_imu(self, m, t):
        acc, gyro, mag = cv.imu_scaled_to_flu((m.xacc, m.yacc, m.zacc),
                                              (m.xgyro, m.ygyro, m.zgyro),
                                              (m.xmag, m.ymag, m.zmag))
        stamp = _stamp(t)
        self.pub_imu.publish(cv.fill_imu(Imu(), stamp, self.p['frame_id'], acc, gyro,
                                         self.p['accel_variance'], self.p['gyro_variance']))
        mm = MagneticField()
        mm.header.stamp = stamp
        mm.header.frame_id = self.p['frame_id']
        cv.fill_vector3(mm.magnetic_field, mag)
        for i in range(3):
            mm.magnetic_field_covariance[4 * i] = self.p['mag_variance']
        self.pub_mag.publish(mm)

    def _on_pressure(self, m, t):
        if not math.isfinite(m.press_abs) or m.press_abs <= 0.0:
            raise ValueError(f'press_abs {m.press_abs}')
        msg = FluidPressure()
        msg.header.stamp = _stamp(t)
        msg.header.frame_id = self.p['frame_id']
        msg.fluid_pressure = cv.hpa_to_pa(m.press_abs)
        msg.variance = self.p['baro_variance']
        self.pub_baro.publish(msg)

    def _on_rc(self, m, t):
        raw = [getattr(m, f'chan{i}_raw') for i in range(1, 19)]
        msg = RcChannels()
        msg.header.stamp = _stamp(t)
        msg.channels_us = cv.rc_channels_list(raw, m.chancount)
        msg.rssi = int(m.rssi)
        self.pub_rc.publish(msg)

    def _on_servo(self, m, t):
        servos = [getattr(m, f'servo{i}_raw') for i in range(1, 9)]
        msg = MotorCommand()
        msg.header.stamp = _stamp(t)
        msg.header.frame_id = self.p['frame_id']
        msg.pwm_us = cv.servo_to_rotors(servos, self.p['servo_to_rotor'])
        msg.armed = self.link.state().armed
        self.pub_servo.publish(msg)

    def _on_statustext(self, m, t):
        text = m.text
        if isinstance(text, (bytes, bytearray)):
            text = text.decode('utf-8', 'replace')
        text = f'autopilot: {text.rstrip(chr(0))}'
        sev = m.severity
        log = self.get_logger()
        if sev <= mavlink.MAV_SEVERITY_CRITICAL:
            log.fatal(text) if sev <= mavlink.MAV_SEVERITY_ALERT else log.error(text)
        elif sev == mavlink.MAV_SEVERITY_ERROR:
            log.error(text)
        elif sev == mavlink.MAV_SEVERITY_WARNING:
            log.warning(text)
        elif sev <= mavlink.MAV_SEVERITY_INFO:
            log.info(text)
        else:
            log.debug(text)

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
        msg = LinkStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.connected = st.connected
        msg.system_id = st.system_id
        msg.component_id = st.component_id
        msg.autopilot = st.autopilot
        msg.vehicle_type = st.vehicle_type
        msg.armed = st.armed
        msg.mode = st.mode
        since = st.seconds_since_heartbeat(time.monotonic())
        msg.seconds_since_heartbeat = float(min(since, 1e9))
        u32 = 0xFFFFFFFF
        msg.packets_received = st.received & u32
        msg.packets_lost = st.lost & u32
        msg.packets_undecodable = st.undecodable & u32
        msg.packets_foreign = st.foreign & u32
        msg.packets_unknown = st.unknown & u32
        msg.packets_rejected_signature = st.rejected_signature & u32
        msg.reboots = st.reboots & u32
        msg.signing_enabled = st.signing_enabled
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
        t = _to_sec(stamp)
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
        self._rc_override = (msg, time.monotonic())

    def _on_att_target(self, msg):
        self._att_target = (msg, time.monotonic())

    def _on_thrust(self, msg):
        self._thrust = (float(msg.data), time.monotonic())

    def _fresh(self, item, now):
        return item is not None and now - item[1] <= self.p['setpoint_timeout']

    def _stop_setpoints(self, why):
        if self._rc_override_active:
            self._rc_override_active = False
            self.link.send('rc_channels_override', self.link.system_id or 0,
                           self.p['target_component'], *([0] * 8), *([0] * 10))
            self.get_logger().warning(f'RC override released ({why})')

    def _send_setpoints(self):
        now = time.monotonic()
        connected = self.link.state().connected
        if self.p['rc_override_enabled']:
            if connected and self._fresh(self._rc_override, now):
                vals = cv.rc_override_values(self._rc_override[0].channels_us)
                self.link.send('rc_channels_override', self.link.system_id or 0,
                               self.p['target_component'], *vals)
                self._rc_override_active = True
            else:
                self._stop_setpoints('stale source' if connected else 'link lost')
        if self.p['attitude_target_enabled'] and connected and \
                self._fresh(self._att_target, now) and self._fresh(self._thrust, now):
            o = self._att_target[0].quaternion
            try:
                q = cv.quat_enu_flu_to_ned_frd((o.x, o.y, o.z, o.w))
            except ValueError:
                self._warn_once('att_bad', 'dropping ~/attitude_target with a bad quaternion')
                return
            boot = self.link.to_boot(self._now()) or 0.0
            ignore_rates = 0b00000111
            self.link.send('set_attitude_target', int(boot * 1e3) & 0xFFFFFFFF,
                           self.link.system_id or 0, self.p['target_component'],
                           ignore_rates, [float(v) for v in q], 0.0, 0.0, 0.0,
                           float(min(1.0, max(0.0, self._thrust[0]))))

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
        mapping = self.link.mode_mapping()
        if mode not in mapping:
            resp.success = False
            resp.message = f'unknown mode {mode!r} for this vehicle'
            return resp
        self.get_logger().info(f'mode {mode} requested by service')
        resp.success, resp.message = self._command(
            mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(mapping[mode]))
        return resp

    def destroy_node(self):
        self.link.stop()
        return super().destroy_node()


def main(args=None):
    # The MAVLink reader thread must get the GIL soon after select() returns: a short switch
    # interval (default 5 ms) keeps the added latency of the 200 Hz streams low.
    sys.setswitchinterval(0.0005)
    try:
        rclpy.init(args=args)
    except RCLError as exc:   # malformed --ros-args or parameter file
        text = re.sub(r',? at \S+:\d+', '', ' '.join(str(exc).split()))
        print(f'bridge_node: cannot start: {text}', file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        try:
            node = BridgeNode()
        except (ParameterException, ValueError, TypeError) as exc:
            text = ' '.join(str(exc).split())
            if 'Reason: ' in text:
                text = text.split('Reason: ', 1)[1].rsplit(': ', 1)[0]
            print(f'bridge_node: bad parameter: {text}; not started', file=sys.stderr)
            code = 2
        else:
            executor = MultiThreadedExecutor(num_threads=2)
            rclpy.spin(node, executor=executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while spin() was building its wait set
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
