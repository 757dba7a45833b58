# State of the attitude controller, published on every change and at 10 Hz.

uint8 SOURCE_IMU = 0     # attitude feedback from /imu/data (DCM)
uint8 SOURCE_VISION = 1  # attitude feedback from /vslam/pose

# stamp = time of this report; frame_id = base_link.
std_msgs/Header header

# Attitude source requested (by RC channel 5 or parameter) and actually in use.
uint8 source_requested
uint8 source_active

# true when vision was requested but its last pose is older than the staleness limit.
bool vision_stale

# true while RC is lost and the failsafe is active.
bool rc_failsafe

# Controller armed (throttle above the arming threshold and RC valid).
bool armed

# Attitude reference (from the RC sticks) and error (reference - estimate) [rad],
# x = roll, y = pitch, z = yaw (FLU body axes).
geometry_msgs/Vector3 reference
geometry_msgs/Vector3 error
