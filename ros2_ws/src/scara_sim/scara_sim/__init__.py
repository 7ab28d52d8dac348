"""In-process engine, rosbag2 recorder, run orchestration, report, motor sizing, sweeps and benchmarks."""
