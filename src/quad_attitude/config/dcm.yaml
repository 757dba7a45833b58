# dcm_node parameters (quad_attitude; DCM estimator, thesis section 3.2),
# written from the table in quad_attitude/parameters.py (edit it there, then rewrite this file
# with scripts/write_params.py). Use with:
#   scripts/ros2run quad_attitude dcm_node --ros-args \
#     --params-file src/quad_attitude/config/dcm.yaml
/dcm_node:
  ros__parameters:
    kp_rp: 1.0  # roll/pitch P gain [rad/s per rad]
    ki_rp: 0.5  # roll/pitch I gain (gyro bias estimate) [rad/s^2 per rad]
    kp_yaw: 0.3  # magnetometer yaw P gain [rad/s per rad]
    ki_yaw: 0.02  # magnetometer yaw I gain [rad/s^2 per rad]
    accel_lpf_tau: 0.0  # accelerometer low-pass time constant, 0 = off [s]
    accel_weight_band: 0.5  # deviation abs(1 - norm(a)/g) at which the accelerometer weight reaches 0
    gravity: 9.80665  # gravity magnitude [m/s^2]
    integral_limit: 0.2  # max gyro bias estimate per axis [rad/s]
    declination: 0.0  # magnetic declination, east positive; 0: magnetic north = ENU +y [rad]
    use_mag: true  # use the magnetometer for yaw
    second_order: true  # second-order kinematic update (false = thesis eq. 3.32)
    mode: robust  # drift correction: 'robust' or 'thesis' (eq. 3.32-3.49, fixed PI gains)
    startup_time: 3.0  # robust: start-up phase (gyro bias averaged while still) [s]
    kp_startup: 2.0  # robust: roll/pitch P gain in the start-up phase [rad/s per rad]
    still_rate: 0.03  # robust: low-passed gyro deviation that ends the still average [rad/s]
    kp_min: 0.2  # robust: roll/pitch P gain at zero accelerometer trust [rad/s per rad]
    accel_noise: 0.02  # robust: RMS of norm(a)/g - 1 that halves the accelerometer trust
    accel_error_ref: 0.015  # robust: roll/pitch disagreement RMS that halves the trust [rad]
    trust_tau: 1.0  # robust: time constant of the trust statistics [s]
    ki_rate_band: 0.3  # robust: body rate at which the bias integral stops [rad/s]
    k_align: 12.0  # robust: accelerometer misalignment adaptation gain, 0 = off [1/rad]
    align_info_half: 0.2  # robust: trusted excitation (integral of w omega^2 dt) at which the misalignment gain has halved, 0 = constant gain [rad^2/s]
    align_limit: 0.05  # robust: max accelerometer misalignment estimate per axis [rad]
    align_significance: 9.0  # robust: misalignment estimate applied per axis as d^2 / (d^2 + this * V), V the sum of its squared increments (a noise walk's variance); 0 = all applied
    mag_error_ref: 0.01  # robust: deviation of the field from its start-up reference (norm(m) / norm(m_ref) - 1 and the vertical component of the unit field, low-passed over 0.1 s) that halves the magnetometer trust
    max_dt: 0.1  # longer stamp gaps are not integrated [s]
    mag_timeout: 0.5  # magnetometer samples older than this are not used [s]
    init_average: 0.25  # average this long of samples for the initial attitude [s]
    init_mag_wait: 1.0  # wait this long for a magnetometer sample before initialising without one [s]
    reset_on_backwards_jump: 1.0  # a stamp this far backwards is a time reset: re-initialise [s]
    orientation_stddev_rp: 0.02  # reported roll/pitch standard deviation (orientation_covariance) [rad]
    orientation_stddev_yaw: 0.05  # reported yaw standard deviation [rad]
    gyro_limit: 35.0  # gyro magnitudes above this are rejected [rad/s]
    accel_limit: 160.0  # accel magnitudes above this are rejected [m/s^2]
    mag_limit: 0.001  # magnetic field magnitudes above this are rejected [T]
    reliable: false  # reliable QoS on /imu/data_raw, /imu/mag and /imu/data (lockstep replay)
