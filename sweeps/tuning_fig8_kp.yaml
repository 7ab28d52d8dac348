# Tuning sweep 1 (docs/gains.md, "Tuning with the simulator"): the A position gain against the A
# speed-loop gain on the paper's Fig. 8 move (A: 0 -> 100 deg at 180 deg/s), at both ends of the
# payload range. Averaged PWM (wide sweep); the chosen point is confirmed switched (tuning_confirm_*.yaml).
#   scripts/sweep sweeps/tuning_fig8_kp.yaml --workers 2        (48 runs, ~3 s each)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null
mode: averaged
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.position_kp_per_s[0]: [20, 30, 45, 60, 80, 100, 130, 150]
  gains_si.speed_kp_A_s_per_rad[0]: [0.6, 0.84, 1.2]
  payload_kg: [0.0, 4.0]
