<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_nodes</name>
  <version>0.1.0</version>
  <description>Simulation nodes for the LPV flight-control stack: plant_node (nonlinear F-16 / paper LPV model) and pilot_node (command profiles)</description>
  <maintainer email="maintainers@lpv-flight-control.invalid">lpv-flight-control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>lpv_ros</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
