# Tuning sweep 3 (docs/gains.md, "Tuning with the simulator"): one position gain for all four axes
# on the paper's Fig. 7 job (every joint its full range at maximum speed, 4 kg): following error
# at Table 1 speed, speed overshoot, torque, faults. Averaged PWM.
#   scripts/sweep sweeps/tuning_fig7_kp.yaml --workers 2        (4 runs, ~20 s each)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig7.yaml
robot: null
mode: averaged
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.position_kp_per_s: [[30, 30, 30, 30], [45, 45, 45, 45], [60, 60, 60, 60], [80, 80, 80, 80]]
