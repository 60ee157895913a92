<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_sim</name>
  <version>0.1.0</version>
  <description>
    The simulator node (eq. (1) of the paper, lockstep or real time) and the formation manager
    node (roster, plug-and-play join and leave, loss handling, formation status) of the USV
    formation node graph, and the topic names, QoS profiles and helpers every node shares.
  </description>
  <maintainer email="maintainers@usv-formation.example.org">USV formation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>usv_formation</exec_depend>
  <exec_depend>usv_formation_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
