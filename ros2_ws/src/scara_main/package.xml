<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scara_main</name>
  <version>0.1.0</version>
  <description>Main controller: teach/program/playback of job programs, third-order trajectory generation, inverse kinematics, encoder-pulse setpoints every 16 ms.</description>
  <maintainer email="scara-sim@example.com">SCARA simulator team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scara_common</exec_depend>
  <exec_depend>scara_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip-only, pinned in requirements.txt (no rosdep key that resolves on Jazzy, Ubuntu 24.04): numba -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
