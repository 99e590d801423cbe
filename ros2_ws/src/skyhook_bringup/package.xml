<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>skyhook_bringup</name>
  <version>0.2.0</version>
  <description>Bringup of the skyhook rig: rig.launch.py, the parameter files, the rig plan and the project launcher for machines without ros2 launch.</description>
  <maintainer email="skyhook-rig@example.com">skyhook rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>skyhook_analysis</exec_depend>
  <exec_depend>skyhook_common</exec_depend>
  <exec_depend>skyhook_controller</exec_depend>
  <exec_depend>skyhook_plant</exec_depend>
  <exec_depend>skyhook_recording</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
