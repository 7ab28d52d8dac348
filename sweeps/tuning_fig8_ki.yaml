# Tuning sweep 2 (docs/gains.md, "Tuning with the simulator"): the A speed-loop integral gain
# (PI zero Ki/Kp = 12.5 .. 100 /s at Kp = 0.84 A s/rad) against the position gain, Fig. 8 move,
# both payload ends. Averaged PWM.
#   scripts/sweep sweeps/tuning_fig8_ki.yaml --workers 2        (24 runs)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null
mode: averaged
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si.position_kp_per_s[0]: [60, 100, 130]
  gains_si.speed_ki_A_per_rad[0]: [10.5, 21.0, 42.0, 84.0]
  payload_kg: [0.0, 4.0]
