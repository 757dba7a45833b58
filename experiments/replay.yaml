# Estimators for scripts/replay.sh: the settings of the experiments, on the bag's /clock.
/dcm_node:
  ros__parameters:
    use_sim_time: true
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: true
    align_delay: 1.0
