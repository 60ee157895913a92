<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_sim</name>
  <version>0.1.0</version>
  <description>
    The simulator node of the USV formation node graph: it owns the simulated vessels and
    integrates eq. (1) of the paper, in lockstep with the policy nodes or in real time.
  </description>
  <maintainer email="maintainers@usv-formation.example.org">USV formation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>usv_formation</exec_depend>
  <exec_depend>usv_formation_msgs</exec_depend>
  <exec_depend>usv_graph</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
