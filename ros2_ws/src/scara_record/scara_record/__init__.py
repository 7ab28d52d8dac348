"""ROS-free recording: CDR serialisation of the contract messages, rosbag2 MCAP bags, recovery of truncated bags."""
