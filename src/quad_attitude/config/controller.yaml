# controller_node parameters (quad_attitude; two-loop PID, thesis
# Table 3.4 gains), written from the table in quad_attitude/parameters.py (edit it there,
# then rewrite this file
# with scripts/write_params.py). Use with:
#   scripts/ros2run quad_attitude controller_node --ros-args \
#     --params-file src/quad_attitude/config/controller.yaml
# Per-axis gains: rate_cmd = kp e + ki integral(e), u = kd (rate_cmd - omega); u is a
# force-equivalent torque input [N] (torque = arm * u). config/gains_table33.yaml and
# config/gains_table34.yaml hold the two thesis gain sets alone.
/controller_node:
  ros__parameters:
    roll.kp: 4.45  # roll angle gain Kp [1/s]
    roll.ki: 0.65  # roll integral gain Ki [1/s^2]
    roll.kd: 1.46  # roll rate gain Kd [N s/rad]
    roll.i_limit: 0.5  # roll clamp of Ki*integral [rad/s]
    roll.rate_limit: 4.0  # roll rate command clamp [rad/s]
    roll.u_limit: 3.0  # roll output clamp (force-equivalent torque) [N]
    pitch.kp: 4.45  # pitch angle gain Kp [1/s]
    pitch.ki: 0.65  # pitch integral gain Ki [1/s^2]
    pitch.kd: 1.61  # pitch rate gain Kd [N s/rad]
    pitch.i_limit: 0.5  # pitch clamp of Ki*integral [rad/s]
    pitch.rate_limit: 4.0  # pitch rate command clamp [rad/s]
    pitch.u_limit: 3.0  # pitch output clamp (force-equivalent torque) [N]
    yaw.kp: 4.45  # yaw angle gain Kp [1/s]
    yaw.ki: 0.65  # yaw integral gain Ki [1/s^2]
    yaw.kd: 2.5  # yaw rate gain Kd [N s/rad]
    yaw.i_limit: 0.5  # yaw clamp of Ki*integral [rad/s]
    yaw.rate_limit: 4.0  # yaw rate command clamp [rad/s]
    yaw.u_limit: 3.0  # yaw output clamp (force-equivalent torque) [N]
    b: 1.42e-07  # thrust coefficient [N/rpm^2]
    d: 1.05e-08  # drag coefficient [N m/rpm^2]
    arm: 0.211  # arm length [m]
    motor_map_slope: 9.829  # motor map Omega = slope PWM + offset (Table 3.1 fit) [rpm/us]
    motor_map_offset: -9463.0  # motor map offset [rpm]
    pwm_min: 1000  # stopped pulse [us]
    pwm_idle: 1100  # lowest armed pulse [us]
    pwm_max: 2000  # highest pulse [us]
    rpm_max: 9900.0  # rotor speed limit [rpm]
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
    imu_sync_timeout: 0.02  # wait at most this long (wall clock) for the /imu/data sample of a raw sample before answering it with the latest attitude; 0 = no wait [s]
    status_rate_hz: 10.0  # status publication rate [Hz]
    vision_delay: 0.0  # a /vslam/pose is used from the first IMU sample stamped more than this after it; in lockstep the vision_delay of sim_node (by then the sim has waited for the frame), 0 = as poses come [s]
