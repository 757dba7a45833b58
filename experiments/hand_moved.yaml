# Thesis Fig. 5.4/5.5: the vehicle on the three-axis gimbal rig is moved by hand through a
# scripted attitude trajectory (motors off) while the IMU (DCM) and V-SLAM both estimate.
# Run: scripts/experiment.sh hand_moved [--out DIR] [--duration S] [--realtime]
/sim_node:
  ros__parameters:
    time_mode: lockstep
    lockstep_wait_command: false
    lockstep_vision: true        # wait for V-SLAM on every frame: results independent of load
    vision_delay: 0.02           # modelled vision processing budget [s]
    lockstep_timeout: 2.0
    rig: gimbal
    single_axis: pitch
    scenario_file: scenario_hand_moved.yaml
    seed: 1
/dcm_node:
  ros__parameters:
    use_sim_time: true
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: true         # the thesis's key press: start from the IMU attitude,
    align_delay: 1.0             # once the DCM has settled (the vehicle is still for 2 s)
