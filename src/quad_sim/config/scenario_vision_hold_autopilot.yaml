# vision_hold flown by ArduPilot (scripts/experiment.sh vision_hold --autopilot): gimbal rig,
# quad_sim as ArduPilot's physics, GUIDED_NOGPS attitude + thrust targets from autopilot_node.
# 0-30 s throttle low: ArduPilot boots, its EKF settles, it is armed (it refuses to arm for
# ~13-20 s after boot). Then the vision_hold script: yaw reference steps on the vision attitude
# (ch 5 high), one second on the autopilot's own attitude (ch 5 low) to exercise the switch, and
# two seconds of vision-computer shutdown (ch 6 high): no targets, the autopilot falls back to
# STABILIZE (bridge_node setpoint_fallback_mode) and returns to GUIDED_NOGPS after it.
duration: 75.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1900, 6: 1000}
  segments:
    - {ch: 3, type: ramp, t0: 30.0, t1: 31.0, from: 1000, to: 1400}    # spin up
    - {ch: 4, type: step, t0: 42.0, until: 50.0, value: 1600}          # yaw right reference
    - {ch: 4, type: step, t0: 50.0, until: 58.0, value: 1400}
    - {ch: 5, type: step, t0: 62.0, until: 63.0, value: 1000}          # the autopilot's own
    - {ch: 6, type: step, t0: 66.0, until: 68.0, value: 1900}          # vision computer off
    - {ch: 3, type: ramp, t0: 72.0, t1: 73.0, from: 1400, to: 1000}    # spin down
