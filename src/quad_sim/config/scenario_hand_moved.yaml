# Thesis experiment 1: the vehicle on the three-axis gimbal is moved by hand while the IMU and
# the vision estimate are compared. Run with rig:=gimbal, lockstep_wait_command:=false.
duration: 40.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1000, 6: 1000}   # motors off, IMU source
hand:
  t0: 2.0          # still for 2 s (filters initialise), then the hand starts
  fade: 2.0
  until: 38.0
  roll:
    - {amplitude_deg: 8.0, freq_hz: 0.13, phase_deg: 0}
    - {amplitude_deg: 4.0, freq_hz: 0.37, phase_deg: 0}
  pitch:
    - {amplitude_deg: 7.0, freq_hz: 0.17, phase_deg: 0}
    - {amplitude_deg: 4.0, freq_hz: 0.29, phase_deg: 0}
  yaw:
    - {amplitude_deg: 30.0, freq_hz: 0.05, phase_deg: 0}
  yaw_rate_deg_s: 0.0
