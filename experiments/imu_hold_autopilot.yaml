# imu_hold (baseline of vision_hold) flown by ArduCopter SITL: quad_sim is ArduPilot's physics (SIM_JSON, lock step
# with the firmware), bridge_node is the MAVLink link, autopilot_node sends GUIDED_NOGPS
# attitude + thrust targets on the vision attitude (RC channel 5 high), folding in the
# vision - autopilot difference. Gimbal rig. Run: scripts/experiment.sh vision_hold --autopilot
/sim_node:
  ros__parameters:
    time_mode: ardupilot         # ArduPilot drives the clock; sim_node publishes camera + truth
    rig: gimbal                  # the thesis rig: attitude free (+-20 deg), position fixed
    camera_rate_hz: 30.0         # V-SLAM keeps up beside the firmware on 2 cores
    scenario_file: scenario_vision_hold_autopilot.yaml
    seed: 1
/bridge_node:
  ros__parameters:
    use_sim_time: true
    connection_url: 'tcp:127.0.0.1:5760'
    mode: GUIDED_NOGPS
    attitude_target_enabled: true
    setpoint_fallback_mode: STABILIZE   # targets stopped (ch 6, autopilot_node gone): pilot
    setpoint_timeout: 1.0        # [s wall] a loaded 2-core machine delays the targets at times
    vision_enabled: true
/dcm_node:
  ros__parameters:
    use_sim_time: true
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: true         # start from the autopilot's attitude (/imu/data remapped to
    align_delay: 20.0            # /mavlink/attitude: its compass heading knows the site's
    #                              declination), settled, before the spin-up at 30 s
/autopilot_node:
  ros__parameters:
    use_sim_time: true
    attitude_source: imu          # the autopilot flies on its own attitude: the baseline
