<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_gap</name>
  <version>0.1.0</version>
  <description>Sim-to-real gap diagnosis of recorded Furuta pendulum runs (no rclpy): residuals, candidate effects, held-out scores.</description>
  <maintainer email="dev@furuta.invalid">Furuta developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>furuta_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
