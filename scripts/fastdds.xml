<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile: a 16 MiB shared-memory segment so 640x480 images stay on SHM, UDP
     on 127.0.0.1 only, and participant announcements every 0.5 s instead of 3 s. A
     participant that joins a running graph (sim_node after the other nodes, a test's probe)
     found its peers' endpoints only after 1.8-2.2 s with the default period, 0.08-0.30 s with
     this one; the cost is ~2 ms CPU per second per participant (bench/README.md). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_big</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_local</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="quad_default" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_big</transport_id>
          <transport_id>udp_local</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
