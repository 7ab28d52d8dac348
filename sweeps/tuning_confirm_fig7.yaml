# Tuning confirmation (docs/gains.md, "Tuning with the simulator"): old (30 /s) and chosen (60 /s)
# position gain on the Fig. 7 job (full range, maximum speed, 4 kg) with switched PWM: worst
# following error per axis (protection.following_error_limit_counts), torque, faults.
#   scripts/sweep sweeps/tuning_confirm_fig7.yaml --workers 2        (2 runs)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig7.yaml
robot: null
mode: switched
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.position_kp_per_s: [[30, 30, 30, 30], [60, 60, 60, 60]]
