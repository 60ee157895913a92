<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>usv_formation</name>
  <version>0.1.0</version>
  <description>
    ROS-free formation core: USV kinematics (eq. 1), formation files, geometry, the per-vessel
    MDP of the paper, metrics and a classical baseline. Imports numpy, PyYAML and the standard
    library only, so the simulator, the policy nodes, the trainer and the evaluator share it.
  </description>
  <maintainer email="engineering@usv-formation.dev">USV formation team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
