# Radio-control receiver channels, as the autopilot reads them.
#
# Channel map (index 0 = channel 1):
#   1 roll, 2 pitch, 3 throttle, 4 yaw  (1500 us = centred stick = 0 deg reference;
#                                        throttle 1040 us or less = motors stopped)
#   5 attitude source (low < 1500 us = IMU, high >= 1500 us = vision)
#   6 vision-computer shutdown request (high = request)

# stamp = time the channels were sampled.
std_msgs/Header header

# Pulse width per channel [us], nominally 1000..2000; 0 = channel absent.
uint16[] channels_us

# Received signal strength, 0..254 (255 = unknown).
uint8 rssi
