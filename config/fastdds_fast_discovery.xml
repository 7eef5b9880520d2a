<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS 2.x participant profile: faster initial discovery announcements
     (10 announcements 50 ms apart, lease announcement 1 s) so that processes on a
     busy machine match in well under a second instead of about 2.8 s. `gear-dynamics
     live` and the node tests use it unless FASTRTPS_DEFAULT_PROFILES_FILE or
     FASTDDS_DEFAULT_PROFILES_FILE is already set. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="gear_dynamics_fast_discovery" is_default_profile="true">
    <rtps>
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
