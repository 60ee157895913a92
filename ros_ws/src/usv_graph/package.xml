<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_graph</name>
  <version>0.1.0</version>
  <description>
    The contract every node of the USV formation graph shares: topic and service names, QoS
    profiles, message conversions, validated parameters, vessel id checks, path resolution and
    the vessel limits file, and node running with the Jazzy shutdown pattern. The simulator,
    the formation manager, the policy nodes and the tools depend on it; it depends on no node.
  </description>
  <maintainer email="maintainers@usv-formation.example.org">USV formation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>usv_formation</exec_depend>
  <exec_depend>usv_formation_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
