# bridge_node parameters (quad_mavlink_bridge), written from the table in
# quad_mavlink_bridge/parameters.py (edit it there, then rewrite this file with
# scripts/write_params.py). Use with:
#   scripts/ros2run quad_mavlink_bridge bridge_node --ros-args \
#     --params-file src/quad_mavlink_bridge/config/bridge.yaml -p connection_url:=/dev/ttyUSB0
#
# connection_url: a serial device (XBee or direct cable) with `baud`, e.g. /dev/ttyUSB0 or
# /dev/serial/by-id/...; udpin:0.0.0.0:14550 (SITL / telemetry over UDP), udpout:host:port,
# tcp:127.0.0.1:5760 (SITL's first serial). Streams (ArduPilot sends only HEARTBEAT until
# asked) are requested with MAV_CMD_SET_MESSAGE_INTERVAL, again every stream_retry until they
# arrive and after every reconnect, watchdog timeout and autopilot reboot; RAW_IMU/SCALED_IMU
# -> /imu/data_raw + /imu/mag, ATTITUDE -> /mavlink/attitude, SCALED_PRESSURE -> /baro,
# RC_CHANNELS -> /rc/in, SERVO_OUTPUT_RAW -> /mavlink/servo_output.
# Signing: never put the key itself in a parameter; with a key file, unsigned / wrongly signed
# frames are counted and dropped. Ground link: every autopilot message is forwarded raw to it;
# nothing comes back unless forward_ground_to_autopilot. Vision: /vslam/pose (or /vslam/pose_cov
# while published) -> VISION_POSITION_ESTIMATE or ATT_POS_MOCAP, reset_counter =
# /vslam/status.reset_count mod 256. Setpoints: sent at setpoint_rate, stopped at once (RC
# override released) when the link drops or the source is older than setpoint_timeout.
# RC override: ArduPilot drops RC_CHANNELS_OVERRIDE (and MANUAL_CONTROL) from any system id but
# SYSID_MYGCS (MAV_GCS_SYSID since 4.6, default 255), silently: the bridge sends them as
# gcs_system_id, everything else as source_system.
/bridge_node:
  ros__parameters:
    connection_url: 'udpin:0.0.0.0:14550'  # pymavlink connection: /dev/ttyUSB0 (serial/XBee), udpin:host:port, udpout:host:port, tcp:host:port
    baud: 57600  # serial baud rate (serial links only) [bit/s]
    target_system: 1  # autopilot system id; 0 = first autopilot heartbeat
    target_component: 1  # autopilot component id
    source_system: 0  # our system id; 0 = the autopilot's
    source_component: 191  # our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)
    gcs_system_id: 255  # sender system id of RC_CHANNELS_OVERRIDE: ArduPilot takes overrides only from SYSID_MYGCS (MAV_GCS_SYSID since 4.6), 255 by default
    heartbeat_timeout: 3.0  # watchdog timeout [s]
    reconnect_max: 4.0  # reconnect back-off cap [s]
    imu_message: raw_imu  # IMU source message: raw_imu or scaled_imu
    rate_attitude: 100.0  # ATTITUDE rate; 0 = leave as is, <0 = stop [Hz]
    rate_imu: 200.0  # RAW_IMU / SCALED_IMU rate [Hz]
    rate_scaled_pressure: 20.0  # SCALED_PRESSURE rate [Hz]
    rate_rc_channels: 20.0  # RC_CHANNELS rate [Hz]
    rate_servo_output_raw: 20.0  # SERVO_OUTPUT_RAW rate [Hz]
    stream_retry: 1.0  # re-send a stream request until it arrives [s]
    signing_key_file: ''  # file with the 32-byte MAVLink 2 signing key (raw or hex); empty = no signing
    signing_link_id: 0  # MAVLink 2 signing link id
    ground_url: ''  # ground link connection (XBee / UDP to a GCS); empty = none
    ground_baud: 57600  # ground link serial baud [bit/s]
    forward_ground_to_autopilot: false  # forward messages from the ground link to the autopilot
    vision_enabled: true  # send /vslam/pose to the autopilot
    vision_message: vision_position_estimate  # vision_position_estimate (roll/pitch/yaw) or att_pos_mocap (quaternion)
    vision_max_rate: 0.0  # cap on vision messages sent; 0 = every pose [Hz]
    gps_origin_enabled: false  # send SET_GPS_GLOBAL_ORIGIN until confirmed
    gps_origin_lat: 0.0  # EKF origin latitude [deg]
    gps_origin_lon: 0.0  # EKF origin longitude [deg]
    gps_origin_alt: 0.0  # EKF origin altitude AMSL [m]
    gps_origin_period: 1.0  # resend period of the origin [s]
    rc_override_enabled: false  # send ~/rc_override as RC_CHANNELS_OVERRIDE
    attitude_target_enabled: false  # send ~/attitude_target + ~/thrust_target as SET_ATTITUDE_TARGET
    setpoint_timeout: 0.3  # setpoints older than this stop at once [s]
    setpoint_rate: 20.0  # setpoint send rate [Hz]
    setpoint_fallback_mode: ''  # when the attitude targets stop (older than setpoint_timeout) while they were being sent: switch the autopilot to this mode (e.g. STABILIZE: the pilot on its own attitude), and back to `mode` when they come again; '' = keep the mode (ArduPilot GUIDED_NOGPS then holds the last target)
    mode: STABILIZE  # flight mode that ~/set_mode requests
    command_timeout: 1.5  # wait for COMMAND_ACK [s]
    servo_to_rotor: [3, 1, 4, 2]  # servo output number driving rotors 1 front, 2 right, 3 rear, 4 left (ArduCopter + frame: 3, 1, 4, 2)
    accel_variance: 0.01  # accelerometer variance [(m/s^2)^2]
    gyro_variance: 1e-05  # gyro variance [(rad/s)^2]
    mag_variance: 1e-12  # magnetometer variance [T^2]
    baro_variance: 4.0  # barometer variance [Pa^2]
    frame_id: base_link  # frame of the body-frame topics
    status_period: 1.0  # LinkStatus period (also sent on every change) [s]
