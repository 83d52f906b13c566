<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>controller_node</name>
  <version>0.1.0</version>
  <description>Virtual-constraint feedback (event-based or transition output) for the step named by the gait manager.</description>
  <maintainer email="maintainers@biped-gait-transition.org">Biped gait-transition maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>biped_interfaces</exec_depend>
  <exec_depend>biped_core</exec_depend>
  <exec_depend>biped_bringup</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
