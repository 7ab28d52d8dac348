"""ROS layer: the rosbag2 recorder node, the graph launcher and the scripts/simulate command line."""
