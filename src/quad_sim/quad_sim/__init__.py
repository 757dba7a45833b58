"""Quadrotor simulator standing in for the vehicle (physics, motors, IMU/mag/baro, camera, rigs,
pilot) and the rosbag2 record/replay tools.
"""
