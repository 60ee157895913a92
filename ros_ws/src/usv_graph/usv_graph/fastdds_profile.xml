<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of every node that usv_graph.node_runner starts. usv_graph.dds writes a
     copy of it with the initial peers of USV_DDS_PEERS and ROS_DOMAIN_ID in the list below and
     points FASTRTPS_DEFAULT_PROFILES_FILE at the copy, unless that variable names a profile of
     the user's own (docs/node_graph.md, "Discovery and DDS configuration"). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="usv_graph_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <!-- A participant that is gone without saying so (SIGKILL, a host or a radio link
             down) is removed, with its writers, when its lease runs out: the simulator then
             stops waiting for that vessel's commands. 8 s with an announcement every 2 s:
             three announcements in a row may be lost, or a participant's threads starved for
             6 s, before a live participant is dropped by mistake (on a 2-core host at a load
             average of 60, a 4 s lease left two of 48 nodes without the manager's data for
             good). Fast DDS's defaults are 20 s and 3 s. -->
        <discovery_config>
          <leaseDuration><sec>8</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>2</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
        <!-- The participant announces itself to every unicast discovery port listed here (one
             per participant id of each peer host), at start and with every announcement, so
             any two participants of the graph discover each other directly, in any order. -->
        <initialPeersList>
          <!-- initial peers -->
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
  <!-- A reliable reader acknowledges a sample only when the writer's next heartbeat asks:
       with Fast DDS's default period of 3 s, a node that waits for its last samples to be
       acknowledged before it stops (usv_graph.node_runner.wait_for_delivery) waited up to
       3 s, and a lost sample was repaired as late. Every 0.5 s bounds both to half a second. -->
  <data_writer profile_name="usv_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>500000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
