# Default vehicle: the thesis quadrotor (THESIS.md §2, Table 3.2 and Table 3.1 fit).
# Every value carries its unit. Loaded by quad_sim.params.load_vehicle().
vehicle:
  mass: 1.045            # total mass [kg]
  Ixx: 10.35e-3          # roll inertia [kg m^2]
  Iyy: 11.41e-3          # pitch inertia [kg m^2]
  Izz: 17.66e-3          # yaw inertia [kg m^2]
  J: 3.94e-5             # rotor + prop inertia about the spin axis [kg m^2]
  b: 1.42e-7             # thrust coefficient, F = b Omega^2 [N / rpm^2]
  d: 1.05e-8             # yaw drag coefficient, Q = d Omega^2 [N m / rpm^2]
  l: 0.211               # arm length, CG to rotor axis [m]
  g: 9.81                # gravity [m/s^2]
  gyroscopic: true       # include the rotor gyroscopic term J (omega x e_z) Omega_r
  spin: 1                # +1 front/rear rotors counter-clockwise seen from above (thesis),
  #                        -1 the reverse (ArduCopter '+' frame) [-]
motor:
  pwm_slope: 9.829       # Table 3.1 fit Omega = slope * PWM + offset [rpm / us]
  pwm_offset: -9463.0    # [rpm]
  pwm_arm: 1040.0        # below this pulse width the rotor is stopped [us]
  rpm_max: 9900.0        # 890 kV x 11.1 V (3S) no-load speed, upper clamp [rpm]
  tau: 0.05              # first-order motor + ESC + prop time constant [s]; 0 = thesis model
