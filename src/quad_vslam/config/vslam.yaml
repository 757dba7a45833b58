# vslam_node parameters: written from quad_vslam/params.py (VSLAM_NODE) by
# scripts/write_params.py; edit the table, not this file.
/vslam_node:
  ros__parameters:
    max_features: 25  # features in the state at most [count]
    min_visible: 12  # add features when fewer are predicted visible [count]
    max_new_per_frame: 6  # features initialised per frame at most [count]
    topup_retry_frames: 4  # frames to wait after a top-up (map not full, enough visible) found no usable corner; 0 = retry every frame [count]
    rho0: 0.1  # initial inverse depth [1/unit]
    rho_var: 0.5  # initial inverse-depth variance [1/unit^2]
    pixel_var: 1.0  # measurement noise R [px^2]
    sigma_a: 10.0  # linear acceleration noise [unit/s^2]
    sigma_alpha: 12.0  # angular acceleration noise [rad/s^2]
    noise_dt_ref: 0.03333333333333333  # the noise sigmas hold at this frame interval, scaled as continuous noise at other rates; 0 = the thesis per-frame form [s]
    init_v_std: 3.0  # initial velocity std [unit/s]
    init_w_std: 1.0  # initial angular-rate std [rad/s]
    patch_half: 10  # patch half size (10 -> 21x21 patches) [px]
    patch_warp: true  # warp patches by the predicted camera rotation
    ncc_min: 0.8  # accept NCC peaks at or above
    unique_margin: 0.1  # reject a match when another correlation peak in the search ellipse scores within this of the best (repeated texture); 0 = off
    distinct_radius: 30.0  # new features need no repeat of their patch this near; 0 = off [px]
    chi2_search: 5.991  # search ellipse chi^2 (2 dof; 5.991 = 95 %)
    chi2_gate: 9.21  # innovation gate chi^2 (2 dof; 9.21 = 99 %)
    max_search_half: 50.0  # search box half size limit [px]
    fail_score: 10.0  # score added when predicted visible and not found
    delete_attempts: 10  # searches before the match-ratio test [count]
    delete_ratio: 0.5  # delete when matched / attempts falls below this
    delete_consecutive: 6  # delete after this many failed searches in a row [count]
    min_feature_distance: 25.0  # new features this far from the predicted ones [px]
    detect_quality: 0.02  # goodFeaturesToTrack quality level
    cartesian_conversion: false  # convert low-linearity features to XYZ
    linearity_threshold: 0.1  # Civera's linearity index threshold
    lost_frames: 8  # frames with nothing matched before LOST [count]
    nis_lost: 40.0  # mean NIS above this ...
    nis_lost_frames: 4  # ... for this many frames in a row -> LOST [count]
    image_time_std: 0.01  # std of when a feature was seen relative to its frame stamp (exposure, rolling-shutter readout, stamp jitter): adds (this x the feature's predicted pixel velocity)^2 along the image motion to the measurement noise; 0 = pixel_var alone (the thesis) [s]
    image_rotation: true  # measure the rotation rate between consecutive frames by aligning small blurred copies of the whole images (constant-velocity model): the prediction follows sudden turns; false = the thesis prediction
    image_rotation_std: 0.008  # std of that rotation per frame [rad]
    image_rotation_max_residual: 0.5  # an alignment that leaves a larger RMS of the normalised intensity difference gives no measurement
    camera_mount_rpy_deg: [0.0, 0.0, 0.0]  # camera mount rotation about body x y z applied to the forward-looking camera_optical mount [deg]
    align_on_start: false  # align a frame's attitude to the /imu/data orientation of its own stamp: the first frame once /imu/data has started (see align_delay)
    align_delay: 0.0  # align_on_start: align at the first frame this long (stamp time) after the first image, once /imu/data has started, so the IMU estimate has settled [s]
    imu_max_age: 0.5  # IMU attitude older than this (vs the image stamp) is not used [s]
    map_frame: map  # map frame
    map_publish_every: 5  # publish /vslam/map every n processed frames [count]
    motion_model: constant_velocity  # 'constant_velocity' (the thesis) or 'gyro' (attitude propagated with the bias-estimated /imu/data_raw gyro; /vslam/pose_fast at the IMU rate)
    rt_priority: 10  # SCHED_FIFO priority of the node's threads (1..99): a frame is processed ahead of every normal process; 0 = normal scheduling at nice. Needs CAP_SYS_NICE or an rtprio limit, else a warning and nice
    nice: -10  # nice value of the node's threads when rt_priority is 0 or refused: below 0 weighs the vision path above normal processes; needs CAP_SYS_NICE or a nice limit, else a warning and the normal priority
    gyro_noise: 0.001  # gyro white-noise density in the filter [rad/s/sqrt(Hz)]
    gyro_scale_noise: 0.1  # relative error of the gyro's rotation against the images' (scale factor, axis misalignment to the camera, the parallax of a rotation about a point behind the camera): rate noise of this fraction of the rate, over a frame interval; 0 = the white noise alone
    gyro_bias_walk: 0.0001  # gyro bias random walk [rad/s^2/sqrt(Hz)]
    gyro_init_bias_std: 0.1  # initial gyro bias std; MEMS gyros start several deg/s off (EuRoC's ADIS16448: 4.5 deg/s) [rad/s]
    latency_compensation: true  # gyro model: apply each frame at its capture stamp through the IMU buffer
    imu_buffer_s: 1.0  # IMU history kept for late frames [s]
    ransac: false  # 1-point RANSAC on the matches (both models)
    ransac_threshold_px: 1.5  # 1-point RANSAC low-innovation inlier threshold [px]
    coarse_to_fine: false  # half-resolution search first when the search box is large (both models)
    pyramid_min_half: 16.0  # search boxes larger than this go coarse-to-fine [px]
