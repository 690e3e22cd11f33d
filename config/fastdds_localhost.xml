<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile: this host only. Every participant of a process that points
  FASTDDS_DEFAULT_PROFILES_FILE (and, for older readers, FASTRTPS_DEFAULT_PROFILES_FILE)
  at this file talks over UDP on the loopback interface and over shared memory, and opens
  no socket on any other interface: a peer in another network namespace that knows this
  host's address cannot reach it (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only limits
  whom we look for, not who may talk to us). The tests and benches use it.
  For a robot laptop, copy it and list the robot's own interfaces instead of 127.0.0.1.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>local_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>loopback_udp</transport_id>
          <transport_id>local_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
