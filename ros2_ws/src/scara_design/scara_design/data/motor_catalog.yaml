# Motor catalog for design sweeps (scara_design.catalog).
#
# Every entry is one DC servo motor in the robot file's units: the `table3` keys are the
# per-axis Table 3 keys of scara.yaml (kgf*cm, V/krpm, ohm, mH, kgf, pulses/rev) and the
# `assumed` keys the per-axis motor/drive values of its `assumed:` section. Choosing a motor
# for an axis replaces exactly these entries of that axis; everything else (gear ratio,
# links, gains, bus voltage, max speed of the speed command) stays as in the robot file.
# The gear ratio belongs to the transmission, not to the motor, so no entry sets it
# (sweep `table3_motors.gear_ratio[i]` separately).
#
# Drive values travel with the motor because they are sized to it: the speed-loop current
# limit is 3 x rated current (the usual peak rating of brushed DC servos) and the current
# A/D full scale sits above that limit (the loader requires limit < full scale).
# The axis's protection thresholds follow (scara_design.catalog.apply_motor): the overcurrent
# trip keeps its ratio to the current limit in the edited file (1.25 x, rounded to 0.5 A;
# the midpoint of limit and A/D full scale if that would reach the full scale), the
# following-error limit in counts scales with the encoder resolution, the I^2t time
# constant stays (its trip level, the rated current, follows from the motor's torque/K_t).
#
# Consistency of every entry (checked by tests/test_sweep.py): K_t [N m/A] = K_b [V s/rad]
# within 1 %, rated torque = rated output / rated speed within 3 %, mechanical time
# constant R J / (K_t K_b) between 0.5 and 15 ms.

motors:
  # ---- the paper's four motors (Table 3); inertia and friction as assumed in scara.yaml ----
  paper_A_200W:
    description: "A-axis motor of the GSIS SCARA, 200 W / 3000 rpm"
    source: "Table 3 (A axis); rotor inertia, viscous friction and drive limits from scara.yaml assumed:"
    table3:
      rated_output_W: 200.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 6.5
      torque_constant_kgfcm_per_A: 1.21
      voltage_constant_V_per_krpm: 12.4
      armature_resistance_ohm: 0.4
      armature_inductance_mH: 0.6
      weight_kgf: 2.0
      encoder_resolution_ppr: 1000
    assumed:
      motor_inertia_kgm2: 1.0e-4
      motor_viscous_friction_Nms_per_rad: 2.0e-5
      current_limit_A: 16.0
      current_adc_full_scale_A: 25.0
  paper_B_120W:
    description: "B-axis motor of the GSIS SCARA, 120 W / 3000 rpm"
    source: "Table 3 (B axis); rotor inertia, viscous friction and drive limits from scara.yaml assumed:"
    table3:
      rated_output_W: 120.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 3.9
      torque_constant_kgfcm_per_A: 0.857
      voltage_constant_V_per_krpm: 8.8
      armature_resistance_ohm: 0.58
      armature_inductance_mH: 0.7
      weight_kgf: 1.8
      encoder_resolution_ppr: 1000
    assumed:
      motor_inertia_kgm2: 0.7e-4
      motor_viscous_friction_Nms_per_rad: 1.2e-5
      current_limit_A: 13.5
      current_adc_full_scale_A: 20.0
  paper_Z_100W:
    description: "Z-axis motor of the GSIS SCARA, 100 W / 3000 rpm"
    source: "Table 3 (Z axis); rotor inertia, viscous friction and drive limits from scara.yaml assumed:"
    table3:
      rated_output_W: 100.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 3.25
      torque_constant_kgfcm_per_A: 0.828
      voltage_constant_V_per_krpm: 8.5
      armature_resistance_ohm: 0.92
      armature_inductance_mH: 0.9
      weight_kgf: 0.98
      encoder_resolution_ppr: 500
    assumed:
      motor_inertia_kgm2: 0.6e-4
      motor_viscous_friction_Nms_per_rad: 1.0e-5
      current_limit_A: 11.5
      current_adc_full_scale_A: 20.0
  paper_W_60W:
    description: "W-axis motor of the GSIS SCARA, 60 W / 3000 rpm"
    source: "Table 3 (W axis); rotor inertia, viscous friction and drive limits from scara.yaml assumed:"
    table3:
      rated_output_W: 60.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 1.9
      torque_constant_kgfcm_per_A: 0.59
      voltage_constant_V_per_krpm: 6.08
      armature_resistance_ohm: 1.07
      armature_inductance_mH: 0.39
      weight_kgf: 0.45
      encoder_resolution_ppr: 500
    assumed:
      motor_inertia_kgm2: 0.3e-4
      motor_viscous_friction_Nms_per_rad: 0.6e-5
      current_limit_A: 9.5
      current_adc_full_scale_A: 15.0

  # ---- plausible alternatives (NOT copied from a vendor catalogue) --------------------------
  # Built by the scaling of the paper's motors: same 3000 rpm rating, K_b chosen so that the
  # back emf at the A/B axes' 3333 rpm (max joint speed) plus R * I_limit stays below the
  # 60 V bus, K_t = K_b in SI, R and J so that R J / (K_t K_b) is in the 3-10 ms range of
  # brushed PM servos of the class, friction 1 % of rated torque at rated speed.
  alt_400W:
    description: "larger A-axis motor, 400 W / 3000 rpm, wound for the 60 V bus"
    source: "scaled from paper_A_200W: twice the rated torque; rotor inertia ~2.4x (longer armature)"
    table3:
      rated_output_W: 400.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 13.0      # 400 W / 314.2 rad/s = 1.273 N m
      torque_constant_kgfcm_per_A: 1.30   # 0.1275 N m/A -> rated current 10 A
      voltage_constant_V_per_krpm: 13.35  # 0.1275 V s/rad; 44.5 V at 3333 rpm
      armature_resistance_ohm: 0.2
      armature_inductance_mH: 0.5
      weight_kgf: 3.2
      encoder_resolution_ppr: 1000
    assumed:
      motor_inertia_kgm2: 2.4e-4    # R J / (Kt Kb) = 2.95 ms
      motor_viscous_friction_Nms_per_rad: 4.0e-5
      current_limit_A: 30.0         # 3 x rated current
      current_adc_full_scale_A: 40.0
  alt_150W:
    description: "intermediate B-axis motor, 150 W / 3000 rpm"
    source: "interpolated between paper_B_120W and paper_A_200W"
    table3:
      rated_output_W: 150.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 4.87      # 150 W / 314.2 rad/s = 0.4775 N m
      torque_constant_kgfcm_per_A: 0.95   # 0.0932 N m/A -> rated current 5.1 A
      voltage_constant_V_per_krpm: 9.75   # 0.0931 V s/rad
      armature_resistance_ohm: 0.45
      armature_inductance_mH: 0.65
      weight_kgf: 2.1
      encoder_resolution_ppr: 1000
    assumed:
      motor_inertia_kgm2: 1.0e-4    # R J / (Kt Kb) = 5.2 ms
      motor_viscous_friction_Nms_per_rad: 1.5e-5
      current_limit_A: 15.0
      current_adc_full_scale_A: 20.0
  alt_30W:
    description: "smaller (cost-down) W-axis motor, 30 W / 3000 rpm"
    source: "scaled down from paper_W_60W: half the rated torque, higher resistance"
    table3:
      rated_output_W: 30.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 0.97      # 30 W / 314.2 rad/s = 0.0955 N m
      torque_constant_kgfcm_per_A: 0.42   # 0.0412 N m/A -> rated current 2.3 A
      voltage_constant_V_per_krpm: 4.31   # 0.0412 V s/rad
      armature_resistance_ohm: 1.6
      armature_inductance_mH: 0.9
      weight_kgf: 0.3
      encoder_resolution_ppr: 500
    assumed:
      motor_inertia_kgm2: 0.08e-4   # R J / (Kt Kb) = 7.5 ms
      motor_viscous_friction_Nms_per_rad: 0.3e-5
      current_limit_A: 7.0
      current_adc_full_scale_A: 10.0
  alt_200W_disc:
    description: "low-inertia printed (disc) armature motor, 200 W / 3000 rpm"
    source: "same rating as paper_A_200W; disc armatures have ~1/3 the rotor inertia and a very low inductance"
    table3:
      rated_output_W: 200.0
      rated_speed_rpm: 3000.0
      rated_torque_kgfcm: 6.5
      torque_constant_kgfcm_per_A: 1.10   # 0.1079 N m/A -> rated current 5.9 A
      voltage_constant_V_per_krpm: 11.3   # 0.1079 V s/rad
      armature_resistance_ohm: 0.35
      armature_inductance_mH: 0.1     # L/R = 0.29 ms: large PWM current ripple at 10 kHz
      weight_kgf: 1.5
      encoder_resolution_ppr: 1000
    assumed:
      motor_inertia_kgm2: 0.35e-4   # R J / (Kt Kb) = 1.05 ms
      motor_viscous_friction_Nms_per_rad: 2.0e-5
      current_limit_A: 17.5
      current_adc_full_scale_A: 25.0
