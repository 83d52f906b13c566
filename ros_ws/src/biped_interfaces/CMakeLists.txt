cmake_minimum_required(VERSION 3.8)
project(biped_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HybridState.msg"
  "msg/TorqueCommand.msg"
  "msg/ImpactEvent.msg"
  "msg/Fault.msg"
  "msg/StepCommand.msg"
  "msg/GaitStatus.msg"
  "msg/SimStatus.msg"
  "msg/PlantInfo.msg"
  "srv/TransitionToGait.srv"
  "srv/ListGaits.srv"
  "srv/SetGainPolicy.srv"
  "srv/ResetSimulation.srv"
  "srv/ApplyPush.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
