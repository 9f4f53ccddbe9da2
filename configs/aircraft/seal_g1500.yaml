# Seal G1500 — the "SEAL working setting OJF final" of the original implementation
# (tudelft/paparazzi, branch never_landing_drone: airframe
# conf/airframes/TUDELFT/indoor_without_90_sh_seal_soaring_pixhawk4_Feb24.xml).
# Units are in the key names; angles may be given as *_deg or *_rad.

airframe:
  name: seal_g1500
  mass_kg: 1.21                   # the paper §V-B: total weight 1210 g (the original code does not state it)
  wing_area_m2: 0.2568            # from Q = 0.5 rho S = 0.1573 kg/m
  air_density_kgpm3: 1.225
  thrust_max_specific_mps2: 38.4  # G1_THRUST 4.0e-3 m/s^2 per motor unit x 9600 units
  motor_bandwidth_radps: 23.57

aero:                             # the lift/drag model, fitted to the simulated wing (configs/plant/seal_g1500.yaml):
                                  # the same NACA 1410 section at the lifting-line angle, CLmax factor and induced
                                  # drag (docs/controller.md "The polar"); fit it to flight data for a real aircraft
  polar: naca1410                 # bundled NACA 1410 section polar (NeuralFoil, Re 150k)
  aoa_scale: 1.300                # 1 / r, r = 1 / (1 + a0 / (pi e AR)) the finite wing's lift-slope ratio
  aoa_offset_deg: 0.19            # -alpha_L0 (1 - r): the zero-lift angle stays the section's
  cl_scale: 0.9                   # the plant's section-to-wing CLmax factor
  cl_offset: 0.0
  cd_scale: 1.0                   # section drag at the same angle ...
  cd_offset: 0.03                 # ... plus the airframe's parasite drag ...
  induced_drag_factor: 0.0427     # ... plus CL^2 / (pi e AR), e = 0.85
  pitch_lift_slope_per_rad: 2.225 # BASE model: LIFTD_ASQ 0.35 / Q 0.1573

controller:
  rate_hz: 100
  preset: SAOS
  position_gain_per_s: [1.0, 1.0, 1.0]
  speed_gain_per_s: [1.0, 1.0, 1.0]
  climb_speed_max_mps: 4.0
  descent_speed_max_mps: 4.0
  accel_up_max_mps2: 4.5
  accel_down_max_mps2: 4.0
  accel_horizontal_base_mps2: 3.0
  accel_horizontal_per_airspeed_mps2: 5.0
  cruise_airspeed_mps: 12.0
  accel_error_horizontal_max_mps2: 6.0
  accel_error_vertical_max_mps2: 9.0
  filter_cutoff_hz: 5.0
  max_bank_deg: 30
  pitch_min_deg: -30
  pitch_max_deg: 10
  critical_aoa_deg: 11.0          # the simulated wing's stall (13.1 deg) less the vane's largest error, 2.1 deg
                                  # (paper §III-A); the original's 8 deg was set for the real aircraft
  aoa_model_min_rad: -0.51
  aoa_model_max_rad: 0.34         # the model's range through the stall (the original's SOARING_MAX_AOA 0.17 rad
                                  # froze its model below the simulated wing's stall, where it hovers at low wind)
  vane_min_airspeed_mps: 6.3
  aoa_limit_min_airspeed_mps: 7.0
  wls:
    gamma: 1000.0
    wv: [1.0, 10.0, 3.0]
    wu: [1.0, 1.0, 1.0]
    reduced_wv: [1.0, 1.0]
    reduced_wu: [1.0, 1.0]
  switching:
    reduced_axes: yz
  research:
    allocation_frame: ned
