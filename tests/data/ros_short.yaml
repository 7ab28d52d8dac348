# Short job for the ROS graph tests: A and B move a few degrees (about 0.2 s of motion).
job: ros_short
robot: null
points:
  p0: {joints: [0.0, 0.0, 0.0, 0.0]}
  p1: {joints: [5.0, -4.0, 2.0, 10.0]}
start: p0
motions:
  - {type: ptp, to: p1, speed: 50, accel: 100, payload: 1.0}
settle: 0.05
