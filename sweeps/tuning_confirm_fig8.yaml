# Tuning confirmation (docs/gains.md, "Tuning with the simulator"): the old (30 /s) and the chosen
# (60 /s) position gain of all axes on the Fig. 8 move with switched PWM, both payload ends.
#   scripts/sweep sweeps/tuning_confirm_fig8.yaml --workers 2        (4 runs)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null
mode: switched
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.position_kp_per_s: [[30, 30, 30, 30], [60, 60, 60, 60]]
  payload_kg: [0.0, 4.0]
