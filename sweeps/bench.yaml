# The benchmark's sweep (scripts/bench: sweep_runs_per_min, sweep_speedup; docs/performance.md): the
# A speed-loop gain against two trajectory speeds on the paper's Fig. 8 move, averaged PWM.
#   scripts/sweep sweeps/bench.yaml --workers 2        (8 runs)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null
mode: averaged
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.speed_kp_A_s_per_rad[0]: [0.6, 0.7, 0.84, 1.0]
  speed_pct: [60, 90]
