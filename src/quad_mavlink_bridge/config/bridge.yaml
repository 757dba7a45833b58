# bridge_node parameters (quad_mavlink_bridge). Use with:
#   scripts/ros2run quad_mavlink_bridge bridge_node --ros-args \
#     --params-file src/quad_mavlink_bridge/config/bridge.yaml
/bridge_node:
  ros__parameters:
    # --- link to the autopilot -------------------------------------------------------
    # pymavlink connection string: a serial device (XBee or direct cable) with `baud`,
    # e.g. /dev/ttyUSB0 or /dev/serial/by-id/...; udpin:0.0.0.0:14550 (SITL / telemetry
    # over UDP), udpout:host:port, tcp:127.0.0.1:5760 (SITL's first serial).
    connection_url: udpin:0.0.0.0:14550
    baud: 57600                  # [bit/s] serial only (XBee default 57600)
    target_system: 1             # autopilot SYSID_THISMAV; 0 = lock on the first autopilot
    target_component: 1          # MAV_COMP_ID_AUTOPILOT1
    source_system: 0             # our system id; 0 = same as the autopilot (companion)
    source_component: 191        # MAV_COMP_ID_ONBOARD_COMPUTER
    heartbeat_timeout: 3.0       # [s] watchdog: connected=false after this long w/o heartbeat
    reconnect_max: 4.0           # [s] cap of the reconnect back-off (starts at 0.25 s)
    # --- streams requested with MAV_CMD_SET_MESSAGE_INTERVAL ----------------------------
    # (ArduPilot sends only HEARTBEAT until asked). [Hz]; 0 = leave alone, <0 = stop.
    # Re-requested every stream_retry seconds until the stream arrives, and again after
    # every reconnect, watchdog timeout and autopilot reboot.
    imu_message: raw_imu         # raw_imu | scaled_imu (ArduPilot fills both with mG, mrad/s)
    rate_imu: 200.0              # -> /imu/data_raw, /imu/mag
    rate_attitude: 100.0         # -> /mavlink/attitude
    rate_scaled_pressure: 20.0   # -> /baro
    rate_rc_channels: 20.0       # -> /rc/in
    rate_servo_output_raw: 20.0  # -> /mavlink/servo_output
    stream_retry: 1.0            # [s]
    # --- MAVLink 2 signing ---------------------------------------------------------------
    # File with the 32-byte key (raw bytes or 64 hex digits); never put the key itself in a
    # parameter. When set, unsigned / wrongly signed frames are counted and dropped.
    signing_key_file: ''
    signing_link_id: 0
    # --- ground link ---------------------------------------------------------------------
    # Every autopilot message is forwarded raw to this link (e.g. the XBee to the ground
    # computer, or udpout:192.168.1.10:14550 to a GCS / MAVProxy). Nothing comes back to
    # the autopilot unless forward_ground_to_autopilot is true.
    ground_url: ''
    ground_baud: 57600
    forward_ground_to_autopilot: false
    # --- vision out ----------------------------------------------------------------------
    # /vslam/pose (or /vslam/pose_cov while published, for the covariance) is sent as
    # vision_position_estimate (NED position + roll/pitch/yaw) or att_pos_mocap (quaternion);
    # reset_counter = /vslam/status.reset_count mod 256. ArduCopter: VISO_TYPE 1,
    # EK3_SRC1_POSXY 6, EK3_SRC1_POSZ 6, EK3_SRC1_YAW 6, EK3_SRC1_VELXY 0, EK3_SRC1_VELZ 0.
    vision_enabled: true
    vision_message: vision_position_estimate
    vision_max_rate: 0.0         # [Hz] 0 = send every pose (the camera rate)
    # Without GPS the EKF needs an origin: SET_GPS_GLOBAL_ORIGIN is resent every
    # gps_origin_period until GLOBAL_POSITION_INT / GPS_GLOBAL_ORIGIN shows it.
    gps_origin_enabled: false
    gps_origin_lat: 0.0          # [deg]
    gps_origin_lon: 0.0          # [deg]
    gps_origin_alt: 0.0          # [m] AMSL
    gps_origin_period: 1.0       # [s]
    # --- optional setpoints (off by default) ---------------------------------------------
    # ~/rc_override (quad_interfaces/RcChannels, 0 = leave channel alone -> 65535) ->
    # RC_CHANNELS_OVERRIDE; ~/attitude_target (geometry_msgs/QuaternionStamped, base_link in
    # map) + ~/thrust_target (std_msgs/Float32, 0..1) -> SET_ATTITUDE_TARGET. Sent at
    # setpoint_rate; stopped at once (RC override released) when the link drops or the
    # source is older than setpoint_timeout.
    rc_override_enabled: false
    attitude_target_enabled: false
    setpoint_timeout: 0.3        # [s]
    setpoint_rate: 20.0          # [Hz]
    # --- arming / mode: only through ~/arm (std_srvs/SetBool) and ~/set_mode (Trigger) ---
    mode: STABILIZE              # mode that ~/set_mode requests (ArduCopter names)
    command_timeout: 1.5         # [s] wait for COMMAND_ACK
    # --- conversions ---------------------------------------------------------------------
    servo_to_rotor: [3, 1, 4, 2] # servo output driving rotor 1 front, 2 right, 3 rear, 4 left
    accel_variance: 0.01         # [(m/s^2)^2]
    gyro_variance: 1.0e-05       # [(rad/s)^2]
    mag_variance: 1.0e-12        # [T^2]
    baro_variance: 4.0           # [Pa^2]
    frame_id: base_link
    status_period: 1.0           # [s] /mavlink/status period (also sent on every change)
