# Check of the tuned A gains (docs/design_tools.md, "Automatic tuning"): the paper-derived gains
# (ours), the best trial of sweeps/tune_fig8_A.yaml (rounded) and Table 4 read as drive units
# (docs/gains.md) on the Fig. 8 move with switched PWM, at 0 kg (the tuned case) and 4 kg.
#   scripts/sweep sweeps/tune_fig8_A_check.yaml --workers 2      (6 runs)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null
mode: switched
settle_band_mm: 0.05
keep_bags: false
grid:
  gains_si:
    - {position_kp_per_s: [60, 60, 60, 60], position_ki_per_s2: [0, 0, 0, 0],        # ours (scara.yaml)
       speed_kp_A_s_per_rad: [0.84, 0.48, 0.17, 0.1], speed_ki_A_per_rad: [42, 24, 8.5, 5.2],
       current_kp_V_per_A: [1.2, 1.4, 1.8, 0.78], current_ki_V_per_A_s: [800, 1160, 1840, 2140]}
    - {position_kp_per_s: [147, 60, 60, 60], position_ki_per_s2: [0, 0, 0, 0],       # tuned (A)
       speed_kp_A_s_per_rad: [1.08, 0.48, 0.17, 0.1], speed_ki_A_per_rad: [116, 24, 8.5, 5.2],
       current_kp_V_per_A: [1.2, 1.4, 1.8, 0.78], current_ki_V_per_A_s: [800, 1160, 1840, 2140]}
    - {position_kp_per_s: [130, 60, 60, 60], position_ki_per_s2: [0, 0, 0, 0],       # Table 4 read (A)
       speed_kp_A_s_per_rad: [0.58, 0.48, 0.17, 0.1], speed_ki_A_per_rad: [3.7, 24, 8.5, 5.2],
       current_kp_V_per_A: [1.2, 1.4, 1.8, 0.78], current_ki_V_per_A_s: [800, 1160, 1840, 2140]}
  payload_kg: [0.0, 4.0]
