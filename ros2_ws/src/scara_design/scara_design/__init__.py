"""ROS-free design tools: run summary, report, motor sizing, motor catalog, parameter sweeps, benchmarks."""
