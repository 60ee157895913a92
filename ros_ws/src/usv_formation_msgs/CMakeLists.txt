cmake_minimum_required(VERSION 3.8)
project(usv_formation_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VesselState.msg"
  "msg/VesselCommand.msg"
  "msg/FormationAssignment.msg"
  "msg/FormationRoster.msg"
  "msg/FollowerStatus.msg"
  "msg/FormationStatus.msg"
  "msg/VesselCounters.msg"
  "msg/SimStatus.msg"
  "srv/JoinFormation.srv"
  "srv/LeaveFormation.srv"
  "srv/SpawnVessel.srv"
  "srv/SetFormation.srv"
  "srv/SetSlot.srv"
  "srv/RemoveVessel.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
