<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scara_bringup</name>
  <version>0.1.0</version>
  <description>ROS layer: the rosbag2 recorder node, the graph launcher and the scripts/simulate command line.</description>
  <maintainer email="scara-sim@example.com">SCARA simulator team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scara_common</exec_depend>
  <exec_depend>scara_ros</exec_depend>
  <exec_depend>scara_record</exec_depend>
  <exec_depend>scara_engine</exec_depend>
  <exec_depend>scara_design</exec_depend>
  <exec_depend>scara_main</exec_depend>
  <exec_depend>scara_axis</exec_depend>
  <exec_depend>scara_servo</exec_depend>
  <exec_depend>scara_plant</exec_depend>
  <!-- scara_axis, scara_servo, scara_plant: the launcher starts their nodes as processes -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
