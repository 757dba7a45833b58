# 
# Per-axis gains of the two-loop PID: rate_cmd = kp e + ki integral(e), u = kd (rate_cmd - omega).
# u is a force-equivalent torque input [N] (torque = arm * u); limits: i_limit on ki*integral
# [rad/s], rate_limit on rate_cmd [rad/s], u_limit on u [N].
/**:
  ros__parameters:
    roll:
      kp: 4.45
      ki: 0.65
      kd: 1.46
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    pitch:
      kp: 4.45
      ki: 0.65
      kd: 1.61
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    yaw:
      kp: 4.45
      ki: 0.65
      kd: 2.50
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
