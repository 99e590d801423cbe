<?xml version="1.0" encoding="UTF-8" ?>
<!-- The skyhook rig nodes' Fast DDS defaults (skyhook_common.dds_profile; docs/design.md, QoS).
     Only two periods differ from Fast DDS's own defaults; each topic's ROS QoS
     (reliability, history, depth) still comes from the node. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="skyhook_rig_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <!-- A participant announces itself every 0.5 s instead of every 3 s, so a node
               started later learns of those already running within 0.5 s. -->
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="skyhook_rig_writer" is_default_profile="true">
    <times>
      <!-- A reliable writer asks its readers for acknowledgements and repair requests
           every 0.1 s instead of every 3 s. -->
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
