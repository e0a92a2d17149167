<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>furuta_cli</name>
  <version>0.1.0</version>
  <description>The furuta command: one verb per job, calling into the packages below it.</description>
  <maintainer email="dev@furuta.invalid">Furuta developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>furuta_common</exec_depend>
  <exec_depend>furuta_sim</exec_depend>
  <exec_depend>furuta_control</exec_depend>
  <exec_depend>furuta_friction</exec_depend>
  <exec_depend>furuta_driver</exec_depend>
  <exec_depend>furuta_gap</exec_depend>
  <exec_depend>furuta_bag</exec_depend>
  <exec_depend>furuta_recorder</exec_depend>
  <exec_depend>furuta_analysis</exec_depend>
  <exec_depend>furuta_bringup</exec_depend>
  <exec_depend>furuta_dashboard</exec_depend>
  <exec_depend>furuta_bench</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
