<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>skyhook_campaign</name>
  <version>0.2.0</version>
  <description>Campaigns of the skyhook rig: grids of averaging, delayed numerics, Floquet verdicts and replica runs with ride metrics, on Dask (a LocalCluster or an existing cluster), resumable, into one Parquet table with plots.</description>
  <maintainer email="skyhook-rig@example.com">skyhook rig developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>skyhook_analysis</exec_depend>
  <exec_depend>skyhook_common</exec_depend>
  <exec_depend>skyhook_controller</exec_depend>
  <exec_depend>skyhook_plant</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
