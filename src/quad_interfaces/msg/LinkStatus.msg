# State of the MAVLink link between this computer and the autopilot.

# stamp = time of this report.
std_msgs/Header header

# true while heartbeats from the autopilot arrive within the watchdog timeout.
bool connected

# MAVLink system / component id of the autopilot [-].
uint8 system_id
uint8 component_id

# MAV_AUTOPILOT and MAV_TYPE of the autopilot's heartbeat (MAVLink enums) [-].
uint8 autopilot
uint8 vehicle_type

# Vehicle armed (MAV_MODE_FLAG_SAFETY_ARMED in the heartbeat).
bool armed

# Flight mode name as the autopilot reports it (e.g. STABILIZE), empty if unknown.
string mode

# Time since the last valid heartbeat from the autopilot [s].
float32 seconds_since_heartbeat

# Packets received, lost (sequence gaps) and undecodable (CRC / framing errors) [count].
uint32 packets_received
uint32 packets_lost
uint32 packets_undecodable
# Frames dropped because they came from another system id [count].
uint32 packets_foreign
# Well-formed frames with message ids this dialect does not know, dropped [count].
uint32 packets_unknown
# Unsigned or wrongly signed frames dropped while signing is enabled [count].
uint32 packets_rejected_signature

# Autopilot reboots detected from its boot time going backwards [count].
uint32 reboots

# MAVLink 2 message signing active on the link.
bool signing_enabled
