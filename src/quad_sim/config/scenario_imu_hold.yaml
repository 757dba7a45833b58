# Attitude hold on the IMU (channel 5 low) on the gimbal: hover throttle, small stick doublets.
duration: 30.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1000, 6: 1000}
  segments:
    - {ch: 3, type: ramp, t0: 1.0, t1: 3.0, from: 1000, to: 1395}
    - {ch: 1, type: step, t0: 8.0, until: 10.0, value: 1600}
    - {ch: 1, type: step, t0: 10.0, until: 12.0, value: 1400}
    - {ch: 2, type: step, t0: 16.0, until: 18.0, value: 1600}
    - {ch: 2, type: step, t0: 18.0, until: 20.0, value: 1400}
    - {ch: 3, type: ramp, t0: 27.0, t1: 29.0, from: 1395, to: 1000}
