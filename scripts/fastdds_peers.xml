<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for a graph split across two hosts (vehicle + ground station), used
     instead of scripts/fastdds.xml (whose UDP transport is whitelisted to 127.0.0.1, so no
     participant can be reached from another host):
       export FASTRTPS_DEFAULT_PROFILES_FILE=$ROOT/scripts/fastdds_peers.xml
       export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
       export ROS_STATIC_PEERS=<the other host's address>
     - the same 16 MiB shared-memory segment for the processes on one host (images to
       vslam_node stay on SHM);
     - UDPv4 on every interface, for the link; the other host is found by unicast through
       ROS_STATIC_PEERS (rmw_fastrtps adds it to the initial peers), which needs no
       multicast (poor on WiFi); maxInitialPeersRange 16 so a host's announcements reach
       up to 16 participants (processes) of the peer, not Fast DDS's default 4;
     - maxMessageSize 1400 keeps every RTPS datagram below a WiFi/Ethernet MTU: a large
       sample (an image) is sent as RTPS fragments instead of one 64 KB UDP datagram that
       the IP layer splits (losing one IP fragment would lose the whole datagram).
     Not here: a default <data_writer> profile with a 0.1 s heartbeatPeriod (quicker repair
     of lost reliable samples) - with it, no endpoint matched across the link at all.
     See README.md, "Vehicle + ground station (two hosts)". -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_big</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_link</transport_id>
        <type>UDPv4</type>
        <maxMessageSize>1400</maxMessageSize>
        <maxInitialPeersRange>16</maxInitialPeersRange>
        <!-- 4 MiB socket buffers: with the 208 KiB default the ground's receive buffer
             overflows in bursts (a loaded machine, a frame's datagrams) and reliable samples
             wait for repair or are lost to a recorder. The kernel caps them at
             net.core.rmem_max / wmem_max: raise those on both hosts
             (sysctl -w net.core.rmem_max=4194304 net.core.wmem_max=4194304). -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="quad_two_hosts" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_big</transport_id>
          <transport_id>udp_link</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
