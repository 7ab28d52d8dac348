# Fig. 7 of the paper: every joint moves its full range at maximum speed with the
# maximum payload (4 kg), the case of the largest motor torques.
# The joints move ONE AT A TIME (sequentially): a synchronised PTP of all four would be
# paced by the slowest axis, so the others would never reach their maximum speed, and the
# A axis is moved with the arm stretched (B = 0), where its inertia is largest. The moves
# of B, Z and W then load the A motor through the coupling inertia D_12 and the Coriolis
# terms (Eq. 7), as the A-axis torque of Fig. 7 shows. Z goes down and back up (lifting
# the payload against gravity). Positioning moves (b_lo, w_lo) are full speed as well.
job: fig7
robot: null
points:
  a_lo:  {joints: [-120.0, 0.0, 0.0, 0.0]}
  a_hi:  {joints: [120.0, 0.0, 0.0, 0.0]}
  b_lo:  {joints: [120.0, -140.0, 0.0, 0.0]}
  b_hi:  {joints: [120.0, 140.0, 0.0, 0.0]}
  z_dn:  {joints: [120.0, 140.0, 150.0, 0.0]}
  z_up:  {joints: [120.0, 140.0, 0.0, 0.0]}
  w_lo:  {joints: [120.0, 140.0, 0.0, -300.0]}
  w_hi:  {joints: [120.0, 140.0, 0.0, 300.0]}
start: a_lo
motions:
  - {type: ptp, to: a_hi, speed: 100, accel: 100, payload: 4.0, dwell: 0.2}
  - {type: ptp, to: b_lo, speed: 100, accel: 100, dwell: 0.2}
  - {type: ptp, to: b_hi, speed: 100, accel: 100, dwell: 0.2}
  - {type: ptp, to: z_dn, speed: 100, accel: 100, dwell: 0.2}
  - {type: ptp, to: z_up, speed: 100, accel: 100, dwell: 0.2}
  - {type: ptp, to: w_lo, speed: 100, accel: 100, dwell: 0.2}
  - {type: ptp, to: w_hi, speed: 100, accel: 100}
settle: 0.3
