# Example sweep (docs/design_tools.md): speed-loop gain of the A axis against two A motors
# and two trajectory speeds on the paper's Fig. 8 move (A: 0 -> 100 deg).
#   scripts/sweep sweeps/example.yaml --workers 2      (results in sweeps/out/example/)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml   # relative to this file
robot: null            # base robot file; null = the paper's SCARA (scara_common/config/scara.yaml)
mode: averaged         # averaged (fast, one RK4 step per 0.2 ms at the mean voltage) | switched
settle_band_mm: 0.05   # TCP error band for settling_time_s (Fig. 11 level)
keep_bags: false       # keep each run's bag (needed for scripts/report on a run dir)
grid:                  # full factorial: 3 x 2 x 2 = 12 runs
  gains_si.speed_kp_A_s_per_rad[0]: [0.5, 0.84, 1.2]
  motor.A: [paper_A_200W, alt_400W]
  speed_pct: [60, 90]
# or, instead of grid:
# random:
#   seed: 1
#   count: 20
#   params:
#     gains_si.speed_kp_A_s_per_rad[0]: {log_uniform: [0.3, 2.0]}
#     gains_si.position_kp_per_s: [[20, 30, 30, 30], [40, 30, 30, 30]]   # a list = choice
#     payload_kg: {uniform: [0.0, 4.0]}
#     motor.W: {choice: [paper_W_60W, alt_30W]}
