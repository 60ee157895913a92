<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_tools</name>
  <version>0.1.0</version>
  <description>
    Command-line tools for the USV formation workspace: `echo` prints the messages of a topic
    as JSON lines (a stand-in for `ros2 topic echo` where ros2cli is not installed);
    `recorder` records topics into rosbag2 bags (MCAP or sqlite3) with rosbags; `analyze`
    scores a recorded run with the formation core's metrics; `mission` runs a whole mission
    (graph, recording, analysis).
  </description>
  <maintainer email="maintainers@usv-formation.example.org">USV formation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosidl_runtime_py</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>usv_formation_msgs</exec_depend>
  <exec_depend>usv_formation</exec_depend>
  <exec_depend>usv_graph</exec_depend>
  <!-- The nodes `mission` starts. -->
  <exec_depend>usv_manager</exec_depend>
  <exec_depend>usv_policy</exec_depend>
  <exec_depend>usv_sim</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
