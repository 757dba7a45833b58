# sim_node parameters (every parameter with its default; see the package README section).
# Use: scripts/ros2run quad_sim sim_node --ros-args --params-file src/quad_sim/config/sim.yaml
/sim_node:
  ros__parameters:
    # time
    time_mode: realtime           # realtime | lockstep
    real_time_factor: 1.0         # realtime pacing [sim s / wall s]
    lockstep_timeout: 1.0         # wall seconds to wait for an answer, then warn and go on
    lockstep_resend: 0.25         # re-publish an unanswered IMU sample after [s] (0 = never)
    lockstep_start_wait: 10.0     # wait at start for the awaited publishers [wall s]
    start_subscribers: 0          # wait for this many /imu/data_raw subscribers before starting
    lockstep_wait_command: true   # lockstep: wait for /motors/command stamped like the IMU sample
    lockstep_vision: false        # lockstep: also wait for /vslam/status per camera frame
    vision_delay: 0.1             # modelled vision processing delay [s]
    duration: 0.0                 # stop at this sim time [s]; 0 = scenario's duration or forever
    on_duration: exit             # exit (code 0) | hold (stop publishing, stay alive)
    exit_linger_s: 0.5            # wall time to let subscribers drain before exiting [s]
    start_time: 1000.0            # sim time of the first tick [s]
    physics_rate_hz: 1200         # RK4 rate [Hz]; 1200 keeps 200 Hz IMU and 60 Hz camera exact
    # scenario and vehicle
    scenario_file: ''             # YAML in config/ (relative) or an absolute path
    vehicle_file: ''              # '' = config/vehicle.yaml
    motor_tau: -1.0               # motor time constant [s]; < 0 = vehicle file (0.05 s); 0 = thesis
    gyroscopic_term: true         # rotor gyroscopic term J
    seed: 0                       # sensor noise seed
    # rig
    rig: gimbal                   # free | gimbal | single_axis
    rig_limit_deg: 20.0           # hard stops [deg]
    single_axis: pitch            # roll | pitch
    restitution: 0.0              # hard-stop bounce [-]
    initial_position: [0.0, 0.0, 1.0]   # [m] in map (room floor at z = 0)
    initial_rpy_deg: [0.0, 0.0, 0.0]    # ZYX Euler [deg]
    ground_z: 0.0                 # floor for the free rig [m]
    # commands
    command_max_age: 0.1          # realtime: older (sim) stamps are stale [s]
    command_timeout: 0.5          # realtime: no valid command this long -> motors off [s]
    # sensors
    imu_rate_hz: 200.0
    mag_rate_hz: 50.0
    baro_rate_hz: 10.0
    rc_rate_hz: 50.0
    ground_truth_rate_hz: 200.0
    gyro_noise_density: 3.0e-4    # [rad/s/sqrt(Hz)]
    gyro_bias_init: 0.005         # [rad/s]
    gyro_bias_walk: 2.0e-5        # [rad/s^2/sqrt(Hz)]
    accel_noise_density: 3.0e-3   # [m/s^2/sqrt(Hz)]
    accel_bias_init: 0.05         # [m/s^2]
    accel_bias_walk: 1.0e-4       # [m/s^3/sqrt(Hz)]
    mag_field_t: 4.8e-5           # [T]
    mag_inclination_deg: 60.0
    mag_declination_deg: 0.0
    mag_noise_t: 3.0e-7           # [T]
    baro_ground_alt_m: 100.0      # [m MSL]
    baro_noise_pa: 2.0            # [Pa]
    # camera
    camera_enabled: true
    camera_width: 640
    camera_height: 480
    camera_fx: 500.0
    camera_fy: 500.0
    camera_cx: -1.0               # < 0 = (width - 1) / 2
    camera_cy: -1.0
    camera_distortion: [0.0, 0.0, 0.0, 0.0, 0.0]   # plumb_bob k1 k2 p1 p2 k3
    camera_rate_hz: 60.0
    camera_exposure_s: 0.008
    camera_noise_std: 2.0
    camera_blur_max_samples: 5    # sub-frames averaged for motion blur (1 = off)
    camera_blur_px_per_sample: 1.0  # image motion per extra sub-frame [px]
    camera_mount_rpy_deg: [0.0, 0.0, 0.0]
    camera_mount_xyz: [0.0, 0.0, 0.0]
    room_bounds: [-4.0, 4.0, -3.0, 3.0, 0.0, 3.0]
    room_seed: 1
