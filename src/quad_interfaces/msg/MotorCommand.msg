# ESC command for the four rotors of the '+' quadrotor.
#
# Rotor order (thesis order, FLU body axes): 1 = front (+x), 2 = right (-y),
# 3 = rear (-x), 4 = left (+y). Rotors 1/3 and 2/4 spin in opposite directions:
#   roll torque  U2 ~ (Omega4^2 - Omega2^2)
#   pitch torque U3 ~ (Omega3^2 - Omega1^2)
#   yaw torque   U4 ~ (-Omega1^2 + Omega2^2 - Omega3^2 + Omega4^2)

# stamp = stamp of the sensor sample (the /imu/data_raw message) this command answers;
# frame_id = base_link.
std_msgs/Header header

# ESC pulse width per rotor [us], 1000..2000; index 0 = rotor 1 (front) ... 3 = rotor 4 (left).
uint16[4] pwm_us

# true when the controller is armed; false means every rotor is commanded to stop.
bool armed
