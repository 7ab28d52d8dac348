# Fig. 8 of the paper: the A axis moves 0 -> 100 deg, the other axes stand still.
# speed 90 % of Table 1's 200 deg/s: the profile cruises at 180 deg/s (peak <= 200 deg/s).
job: fig8
robot: null
points:
  home: {joints: [0.0, 0.0, 0.0, 0.0]}
  a100: {joints: [100.0, 0.0, 0.0, 0.0]}
start: home
motions:
  - {type: ptp, to: a100, speed: 90, accel: 100, payload: 0.0}
settle: 0.3
