<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_analysis</name>
  <version>0.1.0</version>
  <description>From a recorded bag to the signals, metrics and HTML reports of a run, and the inputs of the gap diagnosis (no rclpy).</description>
  <maintainer email="dev@furuta.invalid">Furuta developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>furuta_common</exec_depend>
  <exec_depend>furuta_sim</exec_depend>
  <exec_depend>furuta_friction</exec_depend>
  <exec_depend>furuta_bag</exec_depend>
  <exec_depend>furuta_gap</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
