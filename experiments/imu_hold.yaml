# Baseline for vision_hold: the same flight with the controller on the IMU (DCM) attitude
# (RC channel 5 low); V-SLAM runs and is logged.
# Run: scripts/experiment.sh imu_hold [--out DIR] [--duration S] [--realtime]
/sim_node:
  ros__parameters:
    time_mode: lockstep
    lockstep_wait_command: true
    lockstep_vision: true        # wait for V-SLAM on every frame: results independent of load
    vision_delay: 0.02           # modelled vision processing budget [s]
    lockstep_timeout: 2.0
    rig: gimbal
    single_axis: pitch
    scenario_file: scenario_vision_hold.yaml   # the same RC script as vision_hold
    seed: 1
/dcm_node:
  ros__parameters:
    use_sim_time: true
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: true         # the thesis's key press: start from the IMU attitude,
    align_delay: 1.0             # once the DCM has settled (the vehicle is still for 2 s)
/controller_node:
  ros__parameters:
    use_sim_time: true
    imu_sync_timeout: 0.5        # [s] wall: wait for the DCM (sim time waits in lockstep)
    attitude_source: imu         # overrides channel 5 (high in the shared RC script)
