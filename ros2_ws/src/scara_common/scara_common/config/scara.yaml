# GSIS SCARA robot: the one parameter file.
#
# Values stay in the paper's units (Tables 1-4 of "Integrated Dynamic Modeling and
# Hardware Oriented Control Scheme for a Simulator of an Industrial Robot").
# They are converted to SI in exactly one place: scara_common/params.py.
# Every list is per axis in the order A, B, Z, W.
# Every value the paper does not give sits under `assumed:` or `gains_si:` with
# the reasoning behind it.

table1_specification:
  joint_limits:                 # operational range
    A_deg: [-120.0, 120.0]
    B_deg: [-140.0, 140.0]
    Z_mm: [0.0, 150.0]          # stroke 150 mm; Z positive moves the tool DOWN (P_z = -d2 - d3)
    W_deg: [-300.0, 300.0]
  max_speed:                    # maximum joint speed; trajectories never exceed it
    A_deg_s: 200.0
    B_deg_s: 250.0
    Z_mm_s: 500.0
    W_deg_s: 450.0
  arm_length_mm:
    first: 350.0                # a1
    second: 300.0               # a2
  max_compound_speed_m_s: 3.6
  repeatability_mm: 0.02
  max_payload_kg: 4.0

table2_links:                   # A-link, B-link, Z-link, W-link
  mass_kg: [16.81, 8.71, 0.3, 0.97]
  # Radius of gyration k about the link's joint axis (vertical for all four links):
  # I_axis = m k^2.  Parallel-axis theorem gives the inertia about the CoM:
  # I_zz,com = m (k^2 - c^2) for the arms A, B whose CoM lies c from the joint axis.
  radius_of_gyration_m: [0.290, 0.201, 0.126, 0.009]
  # Mass center c: for A and B the distance from the joint axis along the arm;
  # for Z and W (bodies on the vertical Z/W axis at the tip of arm B) the CoM lies ON
  # that axis and c is its offset along the axis below the link frame, so it does not
  # enter the planar dynamics (I_zz,com = m k^2) and only places the CoM in the URDF.
  mass_center_m: [0.203, 0.162, 0.025, 0.075]

table3_motors:                  # DC servo motors
  rated_output_W: [200.0, 120.0, 100.0, 60.0]
  rated_speed_rpm: [3000.0, 3000.0, 3000.0, 3000.0]
  rated_torque_kgfcm: [6.5, 3.9, 3.25, 1.9]
  torque_constant_kgfcm_per_A: [1.21, 0.857, 0.828, 0.59]
  voltage_constant_V_per_krpm: [12.4, 8.8, 8.5, 6.08]
  armature_resistance_ohm: [0.4, 0.58, 0.92, 1.07]
  armature_inductance_mH: [0.6, 0.7, 0.9, 0.39]
  # "1:n" = n motor revolutions per joint revolution (harmonic drives A, B; gear box W).
  # Z is a ball screw: n3 = 2*pi*theta_m3 / d3 = 785.4 rad of motor per metre of travel,
  # i.e. a screw lead of 2*pi/785.4 m = 8.0 mm per motor revolution.
  gear_ratio: ["1:100", "1:80", "1:785.4", "1:13.3"]
  weight_kgf: [2.0, 1.8, 0.98, 0.45]
  encoder_resolution_ppr: [1000, 1000, 500, 500]   # lines per revolution of the motor shaft

table4_control:
  sampling_time_ms:
    position: 1.6               # Delta T1: axis controller
    speed: 1.0                  # Delta T2: servo driver speed loop
    current: 0.2                # Delta T3: servo driver current loop
  main_period_ms: 16.0          # Section III.2: setpoint every 16 ms, ten points per setpoint
  # Table 4 gains as printed, in the drive's own fixed-point units (not SI).
  # Kept for reference; docs/gains.md relates them to gains_si below.
  drive_units:
    position_kp: [1, 1, 1, 1]
    position_ki: [0, 0, 0, 0]
    speed_kp: [9984, 9984, 5588, 1792]
    speed_ki: [64, 48, 48, 48]

assumed:
  # ---- mechanics the paper does not give ---------------------------------------
  # Rotor inertia of brushed PM DC servo motors of these ratings (1980s catalogue
  # class). Chosen so that the mechanical time constant R J / (Kt Kb) is 3-10 ms,
  # the usual range for such motors: A 2.9 ms, B 5.7 ms, Z 8.4 ms, W 9.6 ms.
  motor_inertia_kgm2: [1.0e-4, 0.7e-4, 0.6e-4, 0.3e-4]
  # Motor viscous friction: 1 % of rated torque at rated speed (bearings, brushes).
  motor_viscous_friction_Nms_per_rad: [2.0e-5, 1.2e-5, 1.0e-5, 0.6e-5]
  # Transmission efficiency: harmonic drive ~0.8 (A, B), ball screw ~0.9 (Z),
  # spur gear box ~0.85 (W). Modelled as an equivalent viscous loss at the motor
  # shaft that dissipates (1 - eta) of the rated power at rated torque and speed:
  # b_gear = (1 - eta) * tau_rated / w_rated (see docs/model.md).
  transmission_efficiency: [0.80, 0.80, 0.90, 0.85]
  # Link-side viscous joint friction (bearings, seals): N m s/rad for A, B, W;
  # N s/m for Z. Small next to the transmission loss.
  joint_viscous_friction: [0.2, 0.1, 5.0, 0.01]
  # Vertical offset of the tool flange below the A-joint frame at Z = 0 (paper's d2).
  d2_mm: 50.0
  # Height of the A-joint frame above the mounting plane (URDF only; no dynamic effect).
  base_height_mm: 400.0
  gravity_m_s2: 9.81
  # ---- sensing --------------------------------------------------------------
  # Quadrature decoding (x4) of the A/B encoder channels: counts per revolution =
  # 4 x lines. A: 4000 counts/rev -> 0.0009 deg of joint; Z: 2000 counts/rev -> 4 um.
  encoder_quadrature: 4
  # ---- axis controller D/A and servo A/D (speed command) ---------------------
  # +-Vmax corresponds to +-max motor speed (Section III.2). 12-bit converters,
  # typical of the era. Max motor speed with headroom over Table 1:
  # A 3333 rpm, B 3333 rpm, Z 3750 rpm, W 998 rpm needed at maximum joint speed.
  speed_command_vmax_V: 10.0
  da_bits: 12
  speed_ad_bits: 12
  max_motor_speed_rpm: [4000.0, 4000.0, 4000.0, 1500.0]
  # ---- servo driver power stage -----------------------------------------------
  # DC bus: back-emf at max speed plus R * I_limit is 48 V on A and 43 V on Z;
  # 60 V leaves 25 % headroom for L di/dt.
  bus_voltage_V: 60.0
  # Triangular carrier at 10 kHz: two carrier cycles per 0.2 ms current period give
  # each motor the five intervals T1..T5 of Fig. 4 (DCV on during T2 and T4), hence
  # 4 switching instants per motor and 4n+1 = 17 fine time intervals (Fig. 5).
  pwm_carrier_hz: 10000.0
  pwm_timer_resolution_ns: 50   # 20 MHz PWM timer: edges fall on a 50 ns grid
  dead_time_us: 4.0             # turn-on delay that prevents shoot-through (BJT bridge)
  storage_time_us: 2.0          # BJT turn-off (storage) delay
  # ---- current sensing and protection ------------------------------------------
  current_adc_bits: 12
  current_adc_full_scale_A: [25.0, 20.0, 20.0, 15.0]   # +-full scale of the shunt amplifier
  # Speed-loop current limit: 3 x rated current (rated torque / Kt), the usual
  # peak rating of brushed DC servos: A 16.1 A, B 13.7 A, Z 11.8 A, W 9.7 A.
  current_limit_A: [16.0, 13.5, 11.5, 9.5]
  # ---- trajectory limits (main controller; "accel: 100" in a job motion) -------------
  # Peak acceleration of the third-order profile (1.5 V/Ta, docs/jobs.md) per joint.
  # Rule: half of what the current-limit torque (Kt x current_limit_A) gives at the
  # worst-case inertia (arm stretched, 4 kg payload, Z lifting against gravity), the rest
  # is left for friction, coupling and tracking: A 1543 -> 750 deg/s^2 (ramp Ta 0.4 s at
  # 200 deg/s), B 4066 -> 2000 deg/s^2 (0.19 s), Z 16.1 -> 7.5 m/s^2 (0.10 s).
  # W could do 78000 deg/s^2 (tiny inertia); it is held to a 0.11 s ramp at 450 deg/s,
  # several position-loop time constants (1/Kp = 17 ms at Kp = 60 /s), so the loops follow.
  max_accel:
    A_deg_s2: 750.0
    B_deg_s2: 2000.0
    Z_mm_s2: 7500.0
    W_deg_s2: 6000.0
  # LIN/CIRC: peak tool acceleration along the path (and the centripetal one on a CIRC).
  # The A axis at its max_accel gives the stretched tool (650 mm) 8.5 m/s^2; 5 m/s^2 keeps
  # a path's joint accelerations well inside that. Speed limit: max_compound_speed_m_s.
  max_cartesian_accel_m_s2: 5.0

gains_si:
  # The gains actually used, in SI. Derivation and tuning: docs/gains.md.
  # Position loop (Eq. 17), 1.6 ms: w_d [rad/s motor] = Kp e + Ki int e dt, e in rad motor.
  # Kp = 60 /s, tuned with the simulator (docs/gains.md, "Tuning with the simulator"): the largest
  # gain with a position-loop phase margin >= 60 deg at every axis's worst inertia (A stretched,
  # 4 kg: 61 deg, gain margin 13 dB); a 100-count setpoint step overshoots <= 5 % there (130 /s,
  # Table 4's drive-unit reading: 28 %). One value for all axes, so LIN/CIRC paths lag equally on
  # every joint. Halves the following error of 30 /s: w / Kp = 3705 counts (A, B) at Table 1 speed.
  position_kp_per_s: [60.0, 60.0, 60.0, 60.0]
  position_ki_per_s2: [0.0, 0.0, 0.0, 0.0]        # Table 4: Ki = 0 (P-only)
  # Speed loop, 1.0 ms: I_d [A] = Kp e_w + Ki int e_w dt, e_w in rad/s motor.
  # Kept as designed (200 rad/s at J_design, Ki/Kp = 50 /s): phase margin >= 54 deg, gain margin
  # >= 11 dB over the D_e range; the sweep gave no better point (lower Ki settles slower, higher Kp
  # costs speed-loop margin on the folded arm and current ripple from pulse counting).
  speed_kp_A_s_per_rad: [0.84, 0.48, 0.17, 0.10]
  speed_ki_A_per_rad: [42.0, 24.0, 8.5, 5.2]
  # Current loop, 0.2 ms: V_d [V] = Kp e_i + Ki int e_i dt; zero cancels L/R, 2000 rad/s.
  current_kp_V_per_A: [1.2, 1.4, 1.8, 0.78]
  current_ki_V_per_A_s: [800.0, 1160.0, 1840.0, 2140.0]

protection:
  # Drive protections (docs/faults.md). A trip is latched until reset().
  # ---- axis controller: following-error limit |r - counts| (encoder counts) ----------
  # P-only position loop (Kp = 60 /s, Table 4 Ki = 0): at constant joint speed the
  # following error is e = n w_joint / Kp rad of motor, i.e. at maximum speed
  # A 3704, B 3704, Z 2083, W 554 counts; measured with the cores on fig7.yaml
  # (4 kg, full range, full speed): A 3705, B 3705, Z 2083, W 555 counts.
  # Limit = 1.5 x that maximum (rounded up to 100 counts): 50 % margin for friction,
  # payload and supply variation. For reference, the D/A saturates (w_d = w_max) at
  # A/B 4444, Z 2222, W 833 counts, so a trip means the loop has been saturated for
  # a while. In joint units: A 5.0 deg, B 6.3 deg, Z 12.7 mm, W 12.2 deg.
  following_error_limit_counts: [5600, 5600, 3200, 900]
  # The error must stay above the limit this long (consecutive 1.6 ms samples) before the
  # axis trips: a lag-monitoring filter time as drives have it (e.g. "position lag filter
  # time"), so a single disturbed sample does not stop the robot. 16 ms = 10 samples; a
  # blocked joint at full speed gains only 0.9 deg of extra lag in that time.
  following_error_filter_ms: 16.0
  # ---- servo driver: instantaneous overcurrent on the sensed current (A/D) --------
  # 1.25 x current_limit_A (rounded to 0.5 A): the current loop never overshoots its
  # limited command by that much in normal operation (fig7.yaml peaks: A 10.1 A,
  # B 8.1 A, Z 5.9 A, W 1.0 A); it must stay below the current A/D full scale
  # [25, 20, 20, 15] A, where the reading clips.
  overcurrent_A: [20.0, 17.0, 14.5, 12.0]
  # ---- servo driver: I^2t thermal model per motor ---------------------------------
  # First-order winding model, tau dX/dt = I^2 - X (X in A^2, the squared equivalent
  # current); trips when X exceeds rated_current^2 (Table 3 rated torque / Kt:
  # A 5.37 A, B 4.55 A, Z 3.93 A, W 3.22 A). Winding thermal time constants of
  # catalogue brushed/ironless DC servos of 60-200 W are 15-45 s (winding to housing;
  # the housing's own constant, 10-20 min, is ignored: worst case, a warm motor).
  # A stall at the current limit (about 3 x rated) trips after
  # t = -tau ln(1 - (I_rated / I)^2) = 0.12 tau: A 4.8 s.
  thermal_time_constant_s: [40.0, 30.0, 30.0, 20.0]
  # ---- main controller: soft joint limits -----------------------------------------
  # The planner keeps every plan inside Table 1's operational range. At run time the
  # main controller trips when the commanded or the measured position leaves that range
  # by more than this overtravel margin (the mechanical end stops are assumed further
  # out). Must exceed one encoder count and the end-of-move overshoot of the loops.
  soft_limit_margin:
    A_deg: 1.0
    B_deg: 1.0
    Z_mm: 1.0
    W_deg: 1.0
  # ---- watchdogs (nodes; scara_common.faults.Watchdog) ------------------------------
  # servo: the speed command arrives every 1.6 ms; three missed commands (4.8 ms =
  # 24 ticks) disable the driver (PWM off).
  # plant (power stage): a PWM schedule arrives every 0.2 ms; with no new schedule for
  # 1.0 ms (5 periods) the bridges are switched off (freewheel), as a drive's
  # PWM-timer watchdog does. Both must be whole 0.2 ms ticks.
  # These are the tick watchdogs of a unit on a wall-clock tick (hardware driver). In the
  # lockstep ROS graph simulated time only advances with the commands, so the nodes use a
  # wall-clock watchdog instead: node parameter watchdog_timeout_s (host, not robot:
  # servo 2 s, plant 3 s; docs/faults.md "Watchdogs in the graph").
  watchdog_ms:
    servo_speed_command: 4.8
    plant_pwm: 1.0
