<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>skyhook_analysis</name>
  <version>0.2.0</version>
  <description>Analysis of the skyhook rig: averaging method, offline delayed-system numerics, the discretized replica, live transmissibility and ride metrics, reports and the paper figures.</description>
  <maintainer email="skyhook-rig@example.com">skyhook rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>skyhook_common</exec_depend>
  <exec_depend>skyhook_controller</exec_depend>
  <exec_depend>skyhook_plant</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
