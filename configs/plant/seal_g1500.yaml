# Seal G1500 as the simulator flies it — the "truth", deliberately not the controller's model
# (configs/aircraft/seal_g1500.yaml). Sources: the paper §V-B (span, wing area, weight); the original
# implementation (tudelft/paparazzi, branch never_landing_drone): its airframe file
# conf/airframes/TUDELFT/indoor_without_90_sh_seal_soaring_pixhawk4_Feb24.xml; the 6-DOF derivatives and
# the estimates: docs/sixdof_derivatives.md. `saos sitl params` lists every key.
name: seal_g1500

geometry:
  mass_kg: 1.21                  # the paper §V-B: total weight 1210 g (the original code does not state it)
  wing_area_m2: 0.2568
  span_m: 1.50
  chord_m: 0.171
  inertia_kgm2: [0.041, 0.036, 0.073]      # estimate: the Eclipson scaled by m b^2 (Iyy may be as low as 0.024)

aero:
  polar: naca1410                # NeuralFoil section data, Re 150k (10.5 m/s x 0.164 m is Re 1.2e5)
  polar_cl_column: nf_CL_Re150k
  polar_cd_column: nf_CD_Re150k
  kink_low_deg: -2.0
  kink_high_deg: 1.0
  oswald_efficiency: 0.85
  cl_max_factor: 0.9             # section CLmax -> wing CLmax
  parasite_drag_coefficient: 0.03   # estimate: fuselage, tail, vane, pitot, markers
  side_force_per_rad: -0.38       # fin -0.23 + the larger fuselage -0.15 (docs/sixdof_derivatives.md §3)
  air_density_kgpm3: 1.225
  stall_margin_deg: 0.0

propulsion:
  thrust_max_n: 46.5             # the original's thrust effectiveness (G1_THRUST x 9600 units = 38.4 m/s^2) x mass
  motor_time_constant_s: 0.042   # ACT_FREQ 23.57 rad/s
  propeller_diameter_m: 0.254    # 10 inch (estimate)
  propeller_drag_coefficient: 0.2   # estimate for a fixed-pitch propeller windmilling at zero throttle
  propeller_drag_fade_throttle: 0.1

inner_loop:
  natural_frequency_radps: [9.2, 9.7, 8.9]   # OJF airframe REF_ERR_P/Q/R 85/95/80
  damping_ratio: [0.9, 0.9, 0.9]             # REF_RATE 16.5/17.5/15
  max_bank_deg: 30
  pitch_min_deg: -30
  pitch_max_deg: 10
  heading_disturbance_deg: 0.0
  heading_disturbance_time_s: 3.0

sixdof:                          # docs/sixdof_derivatives.md §3 (estimates; no tail geometry is published)
  inertia_xz_kgm2: 0.001
  CL_q: 3.0
  Cm_0: 0.04
  Cm_alpha: -0.52
  Cm_q: -11.4
  Cm_alphadot: -3.8
  Cl_beta: -0.08
  Cl_p: -0.55
  Cl_r_0: 0.011
  Cl_r_per_CL: 0.25
  Cn_beta: 0.06
  Cn_p_per_CL: -0.125
  Cn_r: -0.085
  CY_r: 0.18
  CL_de: 0.23
  Cm_de: -1.0                    # the "elevator extension": MAVLab's INDI effectiveness -1.3 .. -1.9
  Cl_da: 0.30
  Cn_da_per_CL: -0.06
  CY_dr: 0.11
  Cl_dr: 0.007
  Cn_dr: -0.07
  max_deflection_deg: [20, 20, 25]
  servo_time_constant_s: 0.0185
  servo_rate_limit_dps: 300

attitude_loop:
  yaw_mode: coordinated
  roll_time_constant_s: 0.2
  pitch_time_constant_s: 0.2
  roll_rate_gains: [0.05, 0.1, 0.37]
  pitch_rate_gains: [0.08, 0.1, 0.47]
  yaw_rate_gains: [0.05, 0.1, 0.29]
  airspeed_trim_mps: 10.7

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
