<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scara_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 glue shared by the SCARA nodes: QoS profiles, message conversion, lockstep inbox, node loop.</description>
  <maintainer email="scara-sim@example.com">SCARA simulator team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>scara_common</exec_depend>
  <exec_depend>scara_record</exec_depend>
  <!-- the message packages: rclpy_msgs imports them by name; builtin_interfaces: the header stamps -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
