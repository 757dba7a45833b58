# vslam_node parameters (ranges and descriptions are declared in quad_vslam/vslam_node.py).
/vslam_node:
  ros__parameters:
    max_features: 15          # features in the state at most (thesis: 15)
    min_visible: 5            # add features when fewer are predicted visible (thesis: 5)
    max_new_per_frame: 4      # features initialised per frame at most
    rho0: 0.1                 # initial inverse depth [1/unit] (thesis)
    rho_var: 0.5              # initial inverse-depth variance [1/unit^2] (thesis)
    pixel_var: 0.25           # measurement noise R [px^2] (thesis)
    sigma_a: 1.0              # linear acceleration noise [unit/s^2]
    sigma_alpha: 12.0         # angular acceleration noise [rad/s^2]
    noise_dt_ref: 0.0333333   # sigmas hold at this frame interval [s]; 0 = thesis form
    init_v_std: 0.05          # initial velocity std [unit/s]
    init_w_std: 0.05          # initial angular-rate std [rad/s]
    patch_half: 10            # 21x21 patches (thesis)
    patch_warp: true          # warp patches by the predicted camera rotation
    ncc_min: 0.80             # NCC acceptance (thesis)
    unique_margin: 0.1        # ambiguous match (second peak this close) rejected; 0 = off
    distinct_radius: 30.0     # new features need no repeat this near [px]; 0 = off
    chi2_search: 5.991        # 95 % search ellipse (2 dof)
    chi2_gate: 9.21           # 99 % innovation gate (2 dof)
    max_search_half: 50.0     # search box half size limit [px]
    fail_score: 10.0          # score added when visible but not found (thesis)
    delete_attempts: 10
    delete_ratio: 0.5
    delete_consecutive: 6
    min_feature_distance: 25.0  # [px]
    detect_quality: 0.02
    cartesian_conversion: false
    linearity_threshold: 0.1
    lost_frames: 8
    nis_lost: 40.0
    nis_lost_frames: 4
    camera_mount_rpy_deg: [0.0, 0.0, 0.0]   # extra rotation of the forward-looking mount
    align_on_start: false
    align_delay: 0.0          # [s] align this long after the first image (IMU settled)
    imu_max_age: 0.5          # [s]
    map_frame: map
    map_publish_every: 5
    # beyond the thesis (defaults keep the thesis filter)
    motion_model: constant_velocity   # or 'gyro': /imu/data_raw drives the attitude prediction
    gyro_noise: 1.0e-3        # gyro white-noise density [rad/s/sqrt(Hz)]
    gyro_bias_walk: 1.0e-4    # gyro bias random walk [rad/s^2/sqrt(Hz)]
    gyro_init_bias_std: 0.1   # [rad/s] (EuRoC's ADIS16448 starts 4.5 deg/s off)
    latency_compensation: true  # gyro: frames applied at their capture stamp
    imu_buffer_s: 1.0         # [s]
    ransac: false             # 1-point RANSAC on the matches
    ransac_threshold_px: 1.5  # [px]
    coarse_to_fine: false     # half-resolution search first for large search boxes
    pyramid_min_half: 16.0    # [px]
