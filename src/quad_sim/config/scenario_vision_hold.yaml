# Thesis experiment 3: closed loop on vision alone (channel 5 high), holding roll/pitch near
# hover on the gimbal and following RC yaw steps.
duration: 40.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1900, 6: 1000}
  segments:
    - {ch: 3, type: ramp, t0: 2.0, t1: 5.0, from: 1000, to: 1395}    # spin up to hover
    - {ch: 4, type: step, t0: 12.0, until: 20.0, value: 1600}        # yaw right reference
    - {ch: 4, type: step, t0: 20.0, until: 28.0, value: 1400}
    - {ch: 3, type: ramp, t0: 36.0, t1: 38.0, from: 1395, to: 1000}  # spin down
