"""bridge_node's parameters, in one table (pure Python: no rclpy, no pymavlink).

The node declares them from `BRIDGE_NODE` (quad_common.node.declare); `config/bridge.yaml`
and the parameter table in the package README are written from it, by
`shipped` (scripts/write_params.py rewrites them; test/test_parameters.py fails when they
differ).
"""
import pathlib

from quad_common.params import markdown, Param, Shipped, yaml_text

from .conversions import ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR

VISION_MESSAGES = ('vision_position_estimate', 'att_pos_mocap')
IMU_MESSAGES = {'raw_imu': 'RAW_IMU', 'scaled_imu': 'SCALED_IMU'}
MAV_COMP_ID_ONBOARD_COMPUTER = 191  # MAVLink common.xml
RATE = (-1.0, 1000.0)  # stream rates [Hz]: 0 = leave as the autopilot has it, < 0 = stop
BAUD = (1200, 3000000)

BRIDGE_NODE = (
    # -- link to the autopilot
    Param('connection_url', 'udpin:0.0.0.0:14550',
          'pymavlink connection: /dev/ttyUSB0 (serial/XBee), udpin:host:port, '
          'udpout:host:port, tcp:host:port'),
    Param('baud', 57600, 'serial baud rate (serial links only)', 'bit/s', BAUD),
    Param('target_system', 1, 'autopilot system id; 0 = first autopilot heartbeat', '',
          (0, 255)),
    Param('target_component', 1, 'autopilot component id', '', (0, 255)),
    Param('source_system', 0, "our system id; 0 = the autopilot's", '', (0, 255)),
    Param('source_component', MAV_COMP_ID_ONBOARD_COMPUTER,
          'our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)', '', (1, 255)),
    Param('gcs_system_id', 255,
          'sender system id of RC_CHANNELS_OVERRIDE: ArduPilot takes overrides only from '
          'SYSID_MYGCS (MAV_GCS_SYSID since 4.6), 255 by default', '', (1, 255)),
    Param('heartbeat_timeout', 3.0, 'watchdog timeout', 's', (0.5, 60.0)),
    Param('reconnect_max', 4.0, 'reconnect back-off cap', 's', (0.1, 60.0)),
    # -- streams requested with MAV_CMD_SET_MESSAGE_INTERVAL
    Param('imu_message', 'raw_imu', 'IMU source message: raw_imu or scaled_imu'),
    Param('rate_attitude', 100.0, 'ATTITUDE rate; 0 = leave as is, <0 = stop', 'Hz', RATE),
    Param('rate_imu', 200.0, 'RAW_IMU / SCALED_IMU rate', 'Hz', RATE),
    Param('rate_scaled_pressure', 20.0, 'SCALED_PRESSURE rate', 'Hz', RATE),
    Param('rate_rc_channels', 20.0, 'RC_CHANNELS rate', 'Hz', RATE),
    Param('rate_servo_output_raw', 20.0, 'SERVO_OUTPUT_RAW rate', 'Hz', RATE),
    Param('stream_retry', 1.0, 're-send a stream request until it arrives', 's', (0.1, 60.0)),
    # -- MAVLink 2 signing
    Param('signing_key_file', '', 'file with the 32-byte MAVLink 2 signing key (raw or hex); '
          'empty = no signing'),
    Param('signing_link_id', 0, 'MAVLink 2 signing link id', '', (0, 255)),
    # -- ground link
    Param('ground_url', '', 'ground link connection (XBee / UDP to a GCS); empty = none'),
    Param('ground_baud', 57600, 'ground link serial baud', 'bit/s', BAUD),
    Param('forward_ground_to_autopilot', False,
          'forward messages from the ground link to the autopilot'),
    # -- vision out
    Param('vision_enabled', True, 'send /vslam/pose to the autopilot'),
    Param('vision_message', 'vision_position_estimate',
          'vision_position_estimate (roll/pitch/yaw) or att_pos_mocap (quaternion)'),
    Param('vision_max_rate', 0.0, 'cap on vision messages sent; 0 = every pose', 'Hz',
          (0.0, 1000.0)),
    Param('gps_origin_enabled', False, 'send SET_GPS_GLOBAL_ORIGIN until confirmed'),
    Param('gps_origin_lat', 0.0, 'EKF origin latitude', 'deg', (-90.0, 90.0)),
    Param('gps_origin_lon', 0.0, 'EKF origin longitude', 'deg', (-180.0, 180.0)),
    Param('gps_origin_alt', 0.0, 'EKF origin altitude AMSL', 'm', (-1000.0, 10000.0)),
    Param('gps_origin_period', 1.0, 'resend period of the origin', 's', (0.1, 60.0)),
    # -- optional setpoints (off by default)
    Param('rc_override_enabled', False, 'send ~/rc_override as RC_CHANNELS_OVERRIDE'),
    Param('attitude_target_enabled', False,
          'send ~/attitude_target + ~/thrust_target as SET_ATTITUDE_TARGET'),
    Param('setpoint_timeout', 0.3, 'setpoints older than this stop at once', 's', (0.02, 5.0)),
    Param('setpoint_rate', 20.0, 'setpoint send rate', 'Hz', (1.0, 200.0)),
    Param('setpoint_fallback_mode', '', 'when the attitude targets stop (older than '
          'setpoint_timeout) while they were being sent: switch the autopilot to this mode '
          '(e.g. STABILIZE: the pilot on its own attitude), and back to `mode` when they come '
          "again; '' = keep the mode (ArduPilot GUIDED_NOGPS then holds the last target)"),
    # -- arming / mode: only through ~/arm and ~/set_mode
    Param('mode', 'STABILIZE', 'flight mode that ~/set_mode requests'),
    Param('command_timeout', 1.5, 'wait for COMMAND_ACK', 's', (0.1, 10.0)),
    # -- conversions
    Param('servo_to_rotor', list(ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR),
          'servo output number driving rotors 1 front, 2 right, 3 rear, 4 left '
          '(ArduCopter + frame: 3, 1, 4, 2)'),
    Param('accel_variance', 0.01, 'accelerometer variance', '(m/s^2)^2', (0.0, 100.0)),
    Param('gyro_variance', 1e-5, 'gyro variance', '(rad/s)^2', (0.0, 100.0)),
    Param('mag_variance', 1e-12, 'magnetometer variance', 'T^2', (0.0, 1.0)),
    Param('baro_variance', 4.0, 'barometer variance', 'Pa^2', (0.0, 1e6)),
    Param('frame_id', 'base_link', 'frame of the body-frame topics'),
    Param('status_period', 1.0, 'LinkStatus period (also sent on every change)', 's',
          (0.05, 60.0)),
)

YAML_HEADER = """bridge_node parameters (quad_mavlink_bridge), written from the table in
quad_mavlink_bridge/parameters.py (edit it there, then rewrite this file with
scripts/write_params.py). Use with:
  scripts/ros2run quad_mavlink_bridge bridge_node --ros-args \\
    --params-file src/quad_mavlink_bridge/config/bridge.yaml -p connection_url:=/dev/ttyUSB0

connection_url: a serial device (XBee or direct cable) with `baud`, e.g. /dev/ttyUSB0 or
/dev/serial/by-id/...; udpin:0.0.0.0:14550 (SITL / telemetry over UDP), udpout:host:port,
tcp:127.0.0.1:5760 (SITL's first serial). Streams (ArduPilot sends only HEARTBEAT until
asked) are requested with MAV_CMD_SET_MESSAGE_INTERVAL, again every stream_retry until they
arrive and after every reconnect, watchdog timeout and autopilot reboot; RAW_IMU/SCALED_IMU
-> /imu/data_raw + /imu/mag, ATTITUDE -> /mavlink/attitude, SCALED_PRESSURE -> /baro,
RC_CHANNELS -> /rc/in, SERVO_OUTPUT_RAW -> /mavlink/servo_output.
Signing: never put the key itself in a parameter; with a key file, unsigned / wrongly signed
frames are counted and dropped. Ground link: every autopilot message is forwarded raw to it;
nothing comes back unless forward_ground_to_autopilot. Vision: /vslam/pose (or /vslam/pose_cov
while published) -> VISION_POSITION_ESTIMATE or ATT_POS_MOCAP, reset_counter =
/vslam/status.reset_count mod 256. Setpoints: sent at setpoint_rate, stopped at once (RC
override released) when the link drops or the source is older than setpoint_timeout.
RC override: ArduPilot drops RC_CHANNELS_OVERRIDE (and MANUAL_CONTROL) from any system id but
SYSID_MYGCS (MAV_GCS_SYSID since 4.6, default 255), silently: the bridge sends them as
gcs_system_id, everything else as source_system."""


def problems(p):
    """[(name, reason)] of the parameter values `p` ({name: value}) that no range can express."""
    out = []
    if p['vision_message'] not in VISION_MESSAGES:
        out.append(('vision_message', f'vision_message must be one of {VISION_MESSAGES}'))
    if p['imu_message'] not in IMU_MESSAGES:
        out.append(('imu_message', f'imu_message must be one of {tuple(IMU_MESSAGES)}'))
    rotor = list(p['servo_to_rotor'])
    if sorted(rotor) != sorted(set(rotor)) or len(rotor) != 4 or min(rotor) < 1:
        out.append(('servo_to_rotor', 'servo_to_rotor must be 4 distinct servo numbers >= 1'))
    return out


def shipped(pkg_dir):
    """config/bridge.yaml and the README table of the package at pkg_dir (quad_common.params)."""
    pkg = pathlib.Path(pkg_dir)
    yaml = yaml_text('bridge_node', BRIDGE_NODE, YAML_HEADER)
    return Shipped(((pkg / 'config' / 'bridge.yaml', yaml),),
                   pkg / 'README.md',
                   (('<!-- parameters: written from quad_mavlink_bridge/parameters.py -->\n',
                     '<!-- end of parameters -->\n', markdown(BRIDGE_NODE)),))
