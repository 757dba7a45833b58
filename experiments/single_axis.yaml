# Thesis Fig. 5.2: single-axis rig (pitch free), RC pitch reference steps, vision in the
# loop (RC channel 5 high).
# Run: scripts/experiment.sh single_axis [--out DIR] [--duration S] [--realtime]
/sim_node:
  ros__parameters:
    time_mode: lockstep
    lockstep_wait_command: true
    lockstep_vision: true        # wait for V-SLAM on every frame: results independent of load
    vision_delay: 0.02           # modelled vision processing budget [s]
    lockstep_timeout: 2.0
    rig: single_axis
    single_axis: pitch
    scenario_file: scenario_single_axis.yaml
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
    attitude_source: rc          # channel 5 of the scenario selects IMU or vision
