<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>biped_sim_node</name>
  <version>0.1.0</version>
  <description>The plant: integrates the hybrid dynamics of the 3D biped in lockstep with the controller, detects impacts, falls and constraint violations.</description>
  <maintainer email="maintainers@biped-gait-transition.org">Biped gait-transition maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>biped_interfaces</exec_depend>
  <exec_depend>biped_core</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>biped_bringup</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
