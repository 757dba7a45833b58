"""DCM IMU attitude estimator, ArduCopter-style two-loop PID attitude controller and the pole-
placement gain design tool.
"""
