"""pymavlink bridge between the ROS graph and an ArduPilot autopilot over serial/XBee, UDP or TCP,
with a ground telemetry link.
"""
