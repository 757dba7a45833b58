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

# Packets received and lost (sequence gaps) from the autopilot [count].
uint32 packets_received
uint32 packets_lost
# Runs of undecodable input from the autopilot: garbage bytes, text (ArduPilot writes its boot
# banner to SERIAL0 before MAVLink starts, so a (re)connect to a booting autopilot shows one),
# CRC-failed or malformed frames; consecutive ones with no valid frame between them count once
# (on UDP: once per datagram) [count].
uint32 packets_undecodable
# Frames dropped because they came from another system id [count].
uint32 packets_foreign
# Well-formed frames with message ids this dialect does not know, dropped [count].
uint32 packets_unknown
# Unsigned or wrongly signed frames dropped while signing is enabled [count].
uint32 packets_rejected_signature
# Undecodable input on the ground link, dropped, counted like packets_undecodable: one per UDP
# datagram holding bytes that are not a valid frame, one per run on a serial / TCP link [count].
uint32 ground_packets_undecodable

# Autopilot reboots detected from its boot time really going back (consecutive samples far
# behind the newest); a clock stall or a burst is never counted as one [count].
uint32 reboots

# MAVLink 2 message signing active on the link.
bool signing_enabled
