"""rosbag2 recording, replay and inspection without rosbag2, via the rosbags library."""
