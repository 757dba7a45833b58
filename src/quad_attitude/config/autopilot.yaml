# autopilot_node parameters (quad_attitude; the stable-mode outer loop for
# an autopilot that holds attitude itself: GUIDED_NOGPS attitude + thrust targets through
# bridge_node), written from the table in quad_attitude/parameters.py (edit it there, then
# rewrite this file
# with scripts/write_params.py). Use with:
#   scripts/ros2run quad_attitude autopilot_node --ros-args \
#     --params-file src/quad_attitude/config/autopilot.yaml
/autopilot_node:
  ros__parameters:
    yaw_mode: heading  # 'heading' (absolute heading reference) or 'rate'
    rc_sign: [1.0, 1.0, 1.0]  # stick signs roll, pitch, yaw (+1 / -1)
    max_angle_deg: 20.0  # roll/pitch reference at full stick (500 us) [deg]
    yaw_max_angle_deg: 90.0  # heading mode: yaw reference at full stick [deg]
    yaw_center_deg: 0.0  # heading mode: yaw reference at centred stick [deg]
    yaw_rate_max_deg: 90.0  # rate mode: yaw rate at full stick [deg/s]
    throttle_cutoff_us: 1040.0  # throttle at or below this: disarmed, motors at pwm_min [us]
    attitude_source: rc  # 'rc' (channel 5 >= 1500 us = vision), 'imu' or 'vision'
    vision_timeout: 0.3  # vision pose older than this (imu stamp - pose stamp) is stale [s]
    vision_max_disagreement_deg: 15.0  # vision roll or pitch further than this from the IMU attitude is not used; 0 = no check [deg]
    vision_sustained_disagreement_deg: 5.0  # vision roll or pitch further than this from the IMU attitude for vision_sustained_s is not used either (a filter locked onto a wrong attitude); 0 = no check [deg]
    vision_sustained_s: 0.5  # see vision_sustained_disagreement_deg [s]
    vision_agree_s: 0.5  # after a disagreement, vision is used again once it agrees for this long [s]
    rc_timeout: 0.5  # no /rc/in for this long (stamp time): failsafe [s]
    attitude_timeout: 0.1  # IMU attitude older than this: motors stopped [s]
    failsafe_throttle_us: 1300.0  # throttle limit during RC failsafe [us]
    failsafe_disarm_s: 5.0  # RC failsafe lasting this long stops the motors [s]
    max_dt: 0.1  # longer gaps between IMU samples are not integrated [s]
    status_rate_hz: 10.0  # status publication rate [Hz]
    correction_tau: 0.5  # low-pass time constant of the vision - autopilot attitude difference folded into the target [s]
    max_correction_deg: 10.0  # a larger vision - autopilot difference is not folded in [deg]
    max_pair_gap: 0.05  # autopilot attitudes further than this from a vision stamp are not paired with it [s]
    on_vision_loss: stabilize  # vision requested (ch 5) but stale or disagreeing: stabilize = no targets (the setpoint_fallback_mode of bridge_node, STABILIZE: the autopilot on its own attitude and the sticks of the pilot), imu = targets on the own attitude of the autopilot
    target_topic: '/bridge_node/attitude_target'  # attitude target out (geometry_msgs/QuaternionStamped, base_link in map)
    thrust_topic: '/bridge_node/thrust_target'  # thrust target out (std_msgs/Float32, 0..1; ArduPilot: climb rate, 0.5 = hold)
