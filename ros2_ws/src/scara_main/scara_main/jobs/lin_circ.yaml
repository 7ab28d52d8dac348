# A LIN and a CIRC motion in the workspace (elbow right, tool 100 mm below the Z-axis top).
# PTP to p_a; LIN p_a -> p_b (300 mm straight, along +y); CIRC p_b -> via -> p_a
# (half circle of radius 150 mm about (400, 0) mm, bulging outwards); PTP home.
job: lin_circ
robot: null
points:
  home: {joints: [0.0, 90.0, 0.0, 0.0]}
  p_a:  {xyz: [400.0, -150.0, -100.0, 0.0], elbow: right}
  p_b:  {xyz: [400.0, 150.0, -100.0, 0.0], elbow: right}
  via:  {xyz: [550.0, 0.0, -100.0, 0.0], elbow: right}
start: home
motions:
  - {type: ptp, to: p_a, speed: 50, dwell: 0.1}
  - {type: lin, to: p_b, speed: 15, accel: 50, dwell: 0.1}
  - {type: circ, via: via, to: p_a, speed: 15, accel: 50, dwell: 0.1}
  - {type: ptp, to: home, speed: 50}
settle: 0.3
