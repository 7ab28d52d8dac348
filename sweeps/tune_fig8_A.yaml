# Automatic tuning (docs/design_tools.md, "Automatic tuning"): the A axis's position and speed
# loop gains for the paper's Fig. 8 move (A 0 -> 100 deg at 90 % speed, 0 kg), averaged PWM.
# Minimise the settling time into the 0.05 mm band after the move, subject to the motor's peak
# capacity and rated RMS torque, no overshoot to speak of and no protection trip.
#   scripts/tune sweeps/tune_fig8_A.yaml --workers 2       (80 trials, under a minute on 2 idle cores)
job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
robot: null            # the paper's SCARA (scara_common/config/scara.yaml) as the base
mode: averaged
settle_band_mm: 0.05
trials: 80
seed: 1
sampler: tpe
startup_trials: 12
params:
  gains_si.position_kp_per_s[0]: {log_uniform: [30, 150]}     # ours: 60; Table 4 read as 130
  gains_si.speed_kp_A_s_per_rad[0]: {log_uniform: [0.4, 1.6]}  # ours: 0.84; Table 4 read as 0.58
  gains_si.speed_ki_A_per_rad[0]: {log_uniform: [5, 120]}      # ours: 42; Table 4 read as 3.7
objective: {minimize: settling_time_s}
constraints:
  peak_capacity_ratio: {max: 1.0}    # peak |K_t I_a| <= current limit x K_t
  rms_torque_ratio: {max: 1.0}       # RMS <= rated torque
  overshoot_pct: {max: 0.1}          # of the 100 deg move
  faults: {max: 0}
