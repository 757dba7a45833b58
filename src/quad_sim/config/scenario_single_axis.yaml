# Thesis experiment 2: single-axis rig (rig:=single_axis single_axis:=pitch), vision source,
# RC pitch steps for 30 s.
duration: 34.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1900, 6: 1000}
  segments:
    - {ch: 3, type: ramp, t0: 1.0, t1: 3.0, from: 1000, to: 1395}
    - {ch: 2, type: step, t0: 6.0, until: 11.0, value: 1600}
    - {ch: 2, type: step, t0: 11.0, until: 16.0, value: 1400}
    - {ch: 2, type: sine, t0: 18.0, until: 30.0, offset: 1500, amplitude: 80, period: 6.0}
    - {ch: 3, type: ramp, t0: 31.0, t1: 33.0, from: 1395, to: 1000}
