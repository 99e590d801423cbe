<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>skyhook_recording</name>
  <version>0.2.0</version>
  <description>Recording and replay of the skyhook rig: rosbag2 bags (MCAP) written, read and repaired, the recorder, replay and live view nodes, and the bag tools (info, compare, rebuild).</description>
  <maintainer email="skyhook-rig@example.com">skyhook rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>skyhook_common</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
