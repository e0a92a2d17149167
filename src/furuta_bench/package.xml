<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_bench</name>
  <version>0.1.0</version>
  <description>The echo floor nodes: a bare two-process rclpy echo with the loop's QoS and message types, the floor furuta bench holds the control loop to.</description>
  <maintainer email="dev@furuta.invalid">Furuta developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>furuta_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
