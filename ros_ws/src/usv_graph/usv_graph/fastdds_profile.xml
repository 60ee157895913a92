<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of every node that usv_graph.node_runner starts (through the
     FASTRTPS_DEFAULT_PROFILES_FILE environment variable, unless that is set already).
     A reliable reader acknowledges a sample only when the writer's next heartbeat asks:
     with Fast DDS's default period of 3 s, a node that waits for its last samples to be
     acknowledged before it stops (usv_graph.node_runner.wait_for_delivery) waited up to 3 s,
     and a lost sample was repaired as late. Every 0.5 s bounds both to half a second. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="usv_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>500000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
