# Health and bookkeeping of the EKF monocular V-SLAM filter, one message per processed frame.

uint8 INITIALIZING = 0  # waiting for the first frame / camera info / features
uint8 TRACKING = 1      # filter running with matched features
uint8 LOST = 2          # filter diverged or lost all features; re-initialising

# stamp = stamp of the camera image this status describes; frame_id = map.
std_msgs/Header header

# One of the state constants above.
uint8 state

# Features in the filter state (map size) [count].
uint16 features_in_map
# Features predicted to be visible in this frame [count].
uint16 features_predicted
# Features matched by active search in this frame [count].
uint16 features_matched
# Features initialised (added to the map) in this frame [count].
uint16 features_added
# Features deleted from the map in this frame [count].
uint16 features_removed

# Mean normalised innovation squared of the matched features (2 dof each) [-].
float32 mean_nis

# Wall-clock processing time of this frame inside the node [ms].
float32 processing_time_ms
# Image stamp -> estimate publication latency [ms].
float32 latency_ms

# Frames that arrived while a frame was being processed and were skipped, since start [count].
uint32 frames_dropped
# Times the filter was (re)initialised since start [count]; increments on every reset.
uint32 reset_count
# Frames received but not processed since start [count]: bad encoding, size differing from
# the camera info, stamp not after the previous one, or rejected by the filter (each kind is
# warned once; this counts every one).
uint32 frames_skipped
# EKF updates skipped since start because the innovation covariance was not positive
# definite (Cholesky failed; the frame's matches were not applied) [count].
uint32 update_failures
# Patch warps that failed since start (the feature was searched with its unwarped patch)
# [count].
uint32 warp_failures
