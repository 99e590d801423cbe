<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>skyhook_plant</name>
  <version>0.2.0</version>
  <description>Virtual quarter-car plant of the skyhook rig: road profiles, the two-DOF quarter-car model, the plant core, the road node and the plant node that owns sim time.</description>
  <maintainer email="skyhook-rig@example.com">skyhook rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>skyhook_common</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
