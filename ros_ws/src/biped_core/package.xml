<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>biped_core</name>
  <version>0.1.0</version>
  <description>ROS-free core of the 3D biped gait-transition controller: model, virtual constraints, hybrid simulation, Poincare analysis, DLQR gains, Algorithm 1, transition and gait design.</description>
  <maintainer email="maintainers@biped-gait-transition.org">Biped gait-transition maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
