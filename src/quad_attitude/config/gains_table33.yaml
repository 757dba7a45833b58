# 
# Per-axis gains of the two-loop PID: rate_cmd = kp e + ki integral(e), u = kd (rate_cmd - omega).
# u is a force-equivalent torque input [N] (torque = arm * u); limits: i_limit on ki*integral
# [rad/s], rate_limit on rate_cmd [rad/s], u_limit on u [N].
/**:
  ros__parameters:
    roll:
      kp: 9.8
      ki: 58.0
      kd: 1.75
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    pitch:
      kp: 9.8
      ki: 58.0
      kd: 1.92
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
    yaw:
      kp: 9.8
      ki: 58.0
      kd: 2.98
      i_limit: 0.5
      rate_limit: 4.0
      u_limit: 3.0
