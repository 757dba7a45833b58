# Thesis Fig. 5.6: gimbal rig, the controller flies on the vision attitude (RC channel 5
# high), the IMU attitude is only logged; RC yaw reference steps.
# Run: scripts/experiment.sh vision_hold [--out DIR] [--duration S] [--realtime]
/sim_node:
  ros__parameters:
    time_mode: lockstep
    lockstep_wait_command: true
    lockstep_vision: true        # wait for V-SLAM on every frame: results independent of load
    vision_delay: 0.02           # modelled vision processing budget [s]
    lockstep_timeout: 2.0
    rig: gimbal
    single_axis: pitch
    scenario_file: scenario_vision_hold.yaml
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
