<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS 2.x profile of the test suite: UDPv4 on the loopback interface only, no shared memory,
     and the faster discovery announcements of config/fastdds_fast_discovery.xml. Shared-memory ports
     outlive a SIGKILLed process (tests kill nodes on purpose and at clean-up) and a later participant on
     the same port could hang in its creation; over UDP a killed process leaves nothing behind. Used with
     ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: under LOCALHOST rmw_fastrtps sets its own transports,
     shared memory included, over this profile's. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="gear_dynamics_tests" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period>
              <sec>0</sec>
              <nanosec>50000000</nanosec>
            </period>
          </initialAnnouncements>
          <leaseAnnouncement>
            <sec>1</sec>
            <nanosec>0</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
