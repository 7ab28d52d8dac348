"""ROS 2 glue shared by the SCARA nodes: QoS, message conversion, lockstep inbox, node loop."""
