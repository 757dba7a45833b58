"""Message stamps as seconds, for any message object with a std_msgs/Header (rclpy's or
rosbags'): pure, so the pure readers of bags and logs use it as the nodes do."""


def stamp_to_s(stamp):
    """builtin_interfaces/Time → seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def header_s(msg):
    """Seconds of msg.header.stamp."""
    return stamp_to_s(msg.header.stamp)
