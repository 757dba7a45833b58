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
    mode: robust                 # 'thesis' = eq. 3.32-3.49 with fixed PI gains
    startup_time: 3.0            # [s] robust: start-up phase (bias averaged while still)
    kp_startup: 2.0              # [rad/s per rad] robust: P gain in the start-up phase
    still_rate: 0.03             # [rad/s] robust: gyro deviation that ends the still average
    kp_min: 0.2                  # [rad/s per rad] robust: P gain at zero accel trust
    accel_noise: 0.02            # [-] robust: |a|/g - 1 RMS that halves the trust
    accel_error_ref: 0.015       # [rad] robust: roll/pitch disagreement that halves the trust
    trust_tau: 1.0               # [s] robust: time constant of the trust statistics
    ki_rate_band: 0.3            # [rad/s] robust: body rate at which the bias integral stops
    k_align: 6.0                 # [1/rad] robust: accel misalignment adaptation, 0 = off
    align_limit: 0.05            # [rad] robust: max accel misalignment estimate per axis
    max_dt: 0.1                  # [s] longer gaps are not integrated
    mag_timeout: 0.5             # [s]
    init_average: 0.25           # [s] samples averaged for the initial attitude
    init_mag_wait: 1.0           # [s]
    reset_on_backwards_jump: 1.0 # [s]
    orientation_stddev_rp: 0.02  # [rad] reported in orientation_covariance
    orientation_stddev_yaw: 0.05 # [rad]
    reliable: false              # true: reliable QoS on the IMU topics (lockstep replay)
