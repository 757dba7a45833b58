"""EKF monocular V-SLAM with inverse-depth features and active search, and the camera capture
node.
"""
