# 
# Per-axis gains of the two-loop PID: rate_cmd = kp e + ki integral(e), u = kd (rate_cmd - omega).
# u is a force-equivalent torque input [N] (torque = arm * u); limits: i_limit on ki*integral
# [rad/s], rate_limit on rate_cmd [rad/s], u_limit on u [N].
/**:
  ros__parameters:
    roll:
      kp: 4.45
      ki: 0.65
      kd: 1.46
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    pitch:
      kp: 4.45
      ki: 0.65
      kd: 1.61
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    yaw:
      kp: 4.45
      ki: 0.65
      kd: 2.50
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    attitude_source: rc          # 'rc' (channel 5 >= 1500 us = vision), 'imu' or 'vision'
    vision_timeout: 0.3          # [s] imu stamp - pose stamp above this: vision stale
    vision_max_disagreement_deg: 15.0   # [deg] vision roll/pitch this far from the IMU: not used
    vision_sustained_disagreement_deg: 5.0   # [deg] ... or this far for vision_sustained_s
    vision_sustained_s: 0.5      # [s]
    vision_agree_s: 0.5          # [s] ... until it agrees (within 5 deg) again for this long
    rc_timeout: 0.5              # [s] no /rc/in for this long: failsafe
    attitude_timeout: 0.1        # [s] IMU attitude older than this: motors stopped
    imu_sync_timeout: 0.02       # [s] wall: wait this long for the /imu/data of a raw sample
    failsafe_throttle_us: 1300.0 # [us] throttle limit during RC failsafe
    failsafe_disarm_s: 5.0       # [s] failsafe this long: motors stop
    max_dt: 0.1                  # [s] longer IMU gaps are not integrated
    max_angle_deg: 20.0          # [deg] roll/pitch reference at 500 us stick deflection
    yaw_mode: heading            # 'heading' (absolute reference) or 'rate'
    yaw_max_angle_deg: 90.0      # [deg] heading mode: reference at 500 us deflection
    yaw_center_deg: 0.0          # [deg] heading mode: reference at 1500 us
    yaw_rate_max_deg: 90.0       # [deg/s] rate mode: rate at 500 us deflection
    rc_sign: [1.0, 1.0, 1.0]     # roll, pitch, yaw stick signs
    throttle_cutoff_us: 1040.0   # [us] throttle at or below: disarmed, motors at pwm_min
    b: 1.42e-7                   # [N/rpm^2] thrust coefficient
    d: 1.05e-8                   # [N m/rpm^2] drag coefficient
    arm: 0.211                   # [m]
    motor_map_slope: 9.829       # [rpm/us] Omega = slope PWM + offset (Table 3.1 fit)
    motor_map_offset: -9463.0    # [rpm]
    pwm_min: 1000                # [us] stopped
    pwm_idle: 1100               # [us] lowest pulse while armed
    pwm_max: 2000                # [us]
    rpm_max: 9900.0              # [rpm] rotor speed limit
    status_rate_hz: 10.0
