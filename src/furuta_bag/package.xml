<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_bag</name>
  <version>0.1.0</version>
  <description>rosbag2 bags written crash-safe and read back, and rig logs (CSV, .mat) imported as bags (no rclpy).</description>
  <maintainer email="dev@furuta.invalid">Furuta developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>furuta_common</exec_depend>
  <exec_depend>furuta_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
