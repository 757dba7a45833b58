# sim_node parameters, every one with its default and unit. Written from
# quad_sim/sim_params.py by scripts/write_params.py; a unit test keeps the two equal.
# Use: scripts/ros2run quad_sim sim_node --ros-args --params-file src/quad_sim/config/sim.yaml
/sim_node:
  ros__parameters:
    time_mode: realtime  # realtime, lockstep, or ardupilot: ArduPilot SITL (--model JSON) drives the clock and the motors over SIM_JSON, and the IMU, RC, mag and baro topics come from the autopilot through bridge_node
    ardupilot_port: 9002  # ardupilot: UDP port the servo packets come to
    ardupilot_rc_port: 5501  # ardupilot: RC-input UDP port of SITL (5501 + 10 per -I instance), fed with the RC of the scenario
    ardupilot_timeout: 5.0  # ardupilot: warn when no servo packet came for this long [s]
    real_time_factor: 1.0  # realtime pacing: sim seconds per wall second
    lockstep_timeout: 1.0  # wall time to wait for an answer in lockstep, then warn and go on [s]
    lockstep_resend: 0.25  # lockstep: re-publish an unanswered IMU sample after this (same stamp; 0 = never) [s]
    lockstep_start_wait: 10.0  # lockstep: wall time to wait at start for the awaited publishers (/motors/command, /vslam/status) [s]
    start_subscribers: 0  # wait (up to lockstep_start_wait) until /imu/data_raw has this many subscribers (and /sim/ground_truth one) before the first tick
    lockstep_wait_command: true  # lockstep waits for /motors/command per IMU sample
    lockstep_vision: false  # lockstep also waits for /vslam/status per camera frame
    vision_delay: 0.1  # modelled vision processing delay [s]
    duration: 0.0  # stop at this sim time; 0 = the scenario's duration or forever [s]
    on_duration: exit  # at duration: exit (code 0) or hold (stop publishing)
    exit_linger_s: 0.5  # wall time to let subscribers drain before exit [s]
    start_time: 1000.0  # sim time of the first tick [s]
    physics_rate_hz: 1200  # RK4 rate (1200 keeps 200 Hz IMU and 60 Hz camera exact) [Hz]
    scenario_file: ''  # pilot/hand scenario YAML (relative: package config dir)
    vehicle_file: ''  # vehicle YAML (empty: package config/vehicle.yaml)
    motor_tau: -1.0  # motor time constant; < 0 = from the vehicle file, 0 = thesis [s]
    gyroscopic_term: true  # rotor gyroscopic term J on/off
    seed: 0  # sensor noise seed
    rig: gimbal  # free, gimbal or single_axis
    rig_limit_deg: 20.0  # hard stops of gimbal / single-axis rig [deg]
    single_axis: pitch  # free axis of the single-axis rig: roll or pitch
    restitution: 0.0  # hard-stop bounce coefficient
    initial_position: [0.0, 0.0, 1.0]  # base_link in map at start (floor at z = 0) [m]
    initial_rpy_deg: [0.0, 0.0, 0.0]  # initial ZYX Euler attitude [deg]
    ground_z: 0.0  # floor height for the free rig [m]
    command_max_age: 0.1  # realtime: commands older than this (sim) are stale [s]
    command_timeout: 0.5  # realtime: no valid command for this long -> motors off [s]
    imu_rate_hz: 200.0  # IMU rate [Hz]
    mag_rate_hz: 50.0  # magnetometer rate [Hz]
    baro_rate_hz: 10.0  # barometer rate [Hz]
    rc_rate_hz: 50.0  # RC rate [Hz]
    ground_truth_rate_hz: 200.0  # ground-truth rate [Hz]
    gyro_noise_density: 0.0003  # gyro white noise [rad/s/sqrt(Hz)]
    gyro_bias_init: 0.005  # initial gyro bias std [rad/s]
    gyro_bias_walk: 2e-05  # gyro bias random walk [rad/s^2/sqrt(Hz)]
    accel_noise_density: 0.003  # accel white noise [m/s^2/sqrt(Hz)]
    accel_bias_init: 0.05  # initial accel bias std [m/s^2]
    accel_bias_walk: 0.0001  # accel bias random walk [m/s^3/sqrt(Hz)]
    mag_field_t: 4.8e-05  # Earth field magnitude [T]
    mag_inclination_deg: 60.0  # field dip below horizontal [deg]
    mag_declination_deg: 0.0  # magnetic declination [deg]
    mag_noise_t: 3e-07  # magnetometer noise per sample [T]
    baro_ground_alt_m: 100.0  # altitude of the map origin above MSL [m]
    baro_noise_pa: 2.0  # barometer noise per sample [Pa]
    camera_enabled: true  # render and publish camera images
    camera_width: 640  # image width [px]
    camera_height: 480  # image height [px]
    camera_fx: 500.0  # focal length x [px]
    camera_fy: 500.0  # focal length y [px]
    camera_cx: -1.0  # principal point x; < 0 = image centre (width - 1) / 2 [px]
    camera_cy: -1.0  # principal point y; < 0 = image centre (height - 1) / 2 [px]
    camera_distortion: [0.0, 0.0, 0.0, 0.0, 0.0]  # plumb_bob k1 k2 p1 p2 k3
    camera_rate_hz: 60.0  # frame rate [Hz]
    camera_exposure_s: 0.008  # exposure (motion blur window) [s]
    camera_noise_std: 2.0  # pixel noise std [grey levels]
    camera_blur_max_samples: 5  # max sub-frames for motion blur (1 = off)
    camera_blur_px_per_sample: 1.0  # image motion per extra blur sub-frame [px]
    camera_mount_rpy_deg: [0.0, 0.0, 0.0]  # extra camera rotation about body x y z on top of forward-looking [deg]
    camera_mount_xyz: [0.0, 0.0, 0.0]  # camera centre in base_link [m]
    room_bounds: [-4.0, 4.0, -3.0, 3.0, 0.0, 3.0]  # room box x0 x1 y0 y1 z0 z1 [m]
    room_seed: 1  # room texture seed
