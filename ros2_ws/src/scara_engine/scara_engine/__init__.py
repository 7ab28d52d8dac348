"""ROS-free engines: the blocks composed in one process, step by step and compiled, on the one schedule."""
