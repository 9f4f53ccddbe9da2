# Eclipson Model C as the simulator flies it — the "truth", deliberately not the controller's model
# (configs/aircraft/eclipson_c.yaml). Sources: the paper §V-B (span, wing area, weight); the original
# implementation (tudelft/paparazzi, branch never_landing_drone): its airframe file
# conf/airframes/TUDELFT/eclipson_indoor_OJF_MAY24.xml (reference model, actuator and thrust settings) and
# its JSBSim model conf/simulator/jsbsim/aircraft/no_90_offset_eclipson_rotorcraft.xml (inertia); the
# 6-DOF derivatives: docs/sixdof_derivatives.md. `saos sitl params` lists every key.
name: eclipson_c

geometry:
  mass_kg: 0.716                 # with vane, pitot and markers
  wing_area_m2: 0.18
  span_m: 1.10
  chord_m: 0.164
  inertia_kgm2: [0.0130, 0.0115, 0.0233]   # the original's JSBSim model (6-DOF plant)

aero:
  polar: naca1410                # NeuralFoil section data, Re 150k (10.5 m/s x 0.164 m is Re 1.2e5)
  polar_cl_column: nf_CL_Re150k
  polar_cd_column: nf_CD_Re150k
  kink_low_deg: -2.0
  kink_high_deg: 1.0
  oswald_efficiency: 0.85
  cl_max_factor: 0.9             # section CLmax -> wing CLmax
  parasite_drag_coefficient: 0.03   # estimate: fuselage, tail, vane, pitot, markers
  side_force_per_rad: -0.3
  air_density_kgpm3: 1.225
  stall_margin_deg: 0.0

propulsion:
  thrust_max_n: 17.2             # the original's thrust effectiveness (G1_THRUST x 9600 units = 24 m/s^2) x mass
  motor_time_constant_s: 0.042   # ACT_FREQ 23.57 rad/s
  propeller_diameter_m: 0.203    # 8 inch
  propeller_drag_coefficient: 0.2   # estimate for a fixed-pitch propeller windmilling at zero throttle
  propeller_drag_fade_throttle: 0.1

inner_loop:
  natural_frequency_radps: [9.2, 9.7, 8.9]   # OJF airframe REF_ERR_P/Q/R 85/95/80
  damping_ratio: [0.9, 0.9, 0.9]             # REF_RATE 16.5/17.5/15
  max_bank_deg: 30
  pitch_min_deg: -30
  pitch_max_deg: 15
  heading_disturbance_deg: 0.0
  heading_disturbance_time_s: 3.0

sixdof:                          # stability axes; rates as p b/2V, q c/2V, r b/2V. Sources and reasoning of
                                 # every value: docs/sixdof_derivatives.md §2 (no tail geometry is published:
                                 # the tail-driven ones rest on assumed tail volumes)
  inertia_xz_kgm2: 0.0           # JSBSim model
  CL_q: 3.0
  Cm_0: 0.04                     # chosen for a near-zero elevator trim at the hover AoA
  Cm_alpha: -0.50                # static margin 0.10 c (assumed)
  Cm_q: -10.0
  Cm_alphadot: -4.0
  Cl_beta: -0.07                 # 3 deg effective dihedral (assumed) + fin
  Cl_p: -0.50
  Cl_r_0: 0.013
  Cl_r_per_CL: 0.25
  Cn_beta: 0.065                 # fin minus fuselage
  Cn_p_per_CL: -0.125
  Cn_r: -0.09
  CY_r: 0.18
  CL_de: 0.27
  Cm_de: -0.80                   # theory -0.81, MAVLab's INDI effectiveness -0.78
  Cl_da: 0.25                    # theory 0.32, INDI 0.21
  Cn_da_per_CL: -0.05
  CY_dr: 0.10
  Cl_dr: 0.007
  Cn_dr: -0.06                   # theory -0.046, INDI -0.10
  max_deflection_deg: [20, 20, 25]
  servo_time_constant_s: 0.0185  # ACT_FREQ 53.94 rad/s
  servo_rate_limit_dps: 300

attitude_loop:                   # the emulated PX4 fw_att_control + fw_rate_control (docs/sixdof_derivatives.md §5)
  yaw_mode: coordinated          # PX4; heading_hold (like the original's INDI) or rudder_mix (ArduPlane default)
  roll_time_constant_s: 0.2      # FW_R_TC: PX4's minimum (default 0.4), nearest the original's INDI loop
  pitch_time_constant_s: 0.2     # FW_P_TC
  roll_rate_gains: [0.05, 0.1, 0.30]    # FW_RR_P, _I, _FF (FF from Cl_p, Cl_da at 10.5 m/s)
  pitch_rate_gains: [0.08, 0.1, 0.50]   # FW_PR_P, _I, _FF
  yaw_rate_gains: [0.05, 0.1, 0.21]     # FW_YR_P, _I, _FF
  airspeed_trim_mps: 10.5        # FW_AIRSPD_TRIM = the tunnel speed

sensors:
  mocap_position_noise_m: 0.0005
  mocap_latency_s: 0.01
  velocity_noise_mps: 0.01
  attitude_noise_deg: 0.1
  imu_accel_noise_mps2: 0.05
  imu_latency_s: 0.004
  airspeed_noise_mps: 0.1
  aoa_noise_deg: 0.6
  aoa_min_airspeed_mps: 6.3
  air_data_latency_s: 0.01
