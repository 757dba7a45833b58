# dcm_node defaults (DCM estimator, thesis section 3.2).
/**:
  ros__parameters:
    kp_rp: 1.0                   # [rad/s per rad] roll/pitch P gain
    ki_rp: 0.5                   # [rad/s^2 per rad] roll/pitch I gain (bias estimate)
    kp_yaw: 0.3                  # [rad/s per rad] magnetometer yaw P gain
    ki_yaw: 0.02                 # [rad/s^2 per rad]
    accel_lpf_tau: 0.0           # [s] accelerometer low-pass time constant (0 = off)
    accel_weight_band: 0.5       # [-] |1 - |a|/g| where the accel weight reaches 0
    gravity: 9.80665             # [m/s^2]
    integral_limit: 0.2          # [rad/s] max bias estimate per axis
    declination: 0.0             # [rad] east positive; 0: magnetic north = ENU +y
    use_mag: true
    second_order: true           # false = first-order update of eq. 3.32
    max_dt: 0.1                  # [s] longer gaps are not integrated
    mag_timeout: 0.5             # [s]
    init_average: 0.25           # [s] samples averaged for the initial attitude
    init_mag_wait: 1.0           # [s]
    reset_on_backwards_jump: 1.0 # [s]
    orientation_stddev_rp: 0.02  # [rad] reported in orientation_covariance
    orientation_stddev_yaw: 0.05 # [rad]
