# Eclipson Model C — the wind-tunnel (TU Delft OJF, May/June 2024) setting of the original
# implementation (tudelft/paparazzi, branch never_landing_drone: airframe
# conf/airframes/TUDELFT/eclipson_indoor_OJF_MAY24.xml, read by
# sw/airborne/firmwares/rotorcraft/guidance/guidance_indi_hybrid_fixedwing_soaring.c).
# Units are in the key names; angles may be given as *_deg or *_rad. `saos config params` lists
# every key with its meaning and range.

airframe:
  name: eclipson_c
  mass_kg: 0.716                  # flying mass: the paper §V-B, total weight 716 g
  wing_area_m2: 0.18              # Q = 0.5 rho S = 0.1103 kg/m, as in the original
  air_density_kgpm3: 1.225
  thrust_max_specific_mps2: 24.0  # G1_THRUST 2.5e-3 m/s^2 per motor unit x 9600 units
  motor_bandwidth_radps: 23.57    # ACT_FREQ of the motor

aero:                             # the lift/drag model, fitted to the simulated wing (configs/plant/eclipson_c.yaml):
                                  # the same NACA 1410 section at the lifting-line angle, CLmax factor and induced
                                  # drag (docs/controller.md "The polar"); fit it to flight data for a real aircraft
  polar: naca1410                 # bundled NACA 1410 section polar (NeuralFoil, Re 150k)
  aoa_scale: 1.391                # 1 / r, r = 1 / (1 + a0 / (pi e AR)) the finite wing's lift-slope ratio
  aoa_offset_deg: 0.23            # -alpha_L0 (1 - r): the zero-lift angle stays the section's
  cl_scale: 0.9                   # the plant's section-to-wing CLmax factor
  cl_offset: 0.0
  cd_scale: 1.0                   # section drag at the same angle ...
  cd_offset: 0.03                 # ... plus the airframe's parasite drag ...
  induced_drag_factor: 0.0557     # ... plus CL^2 / (pi e AR), e = 0.85
  pitch_lift_slope_per_rad: 5.0   # BASE model: LIFTD_ASQ 0.5515 / Q 0.1103

controller:
  rate_hz: 100
  preset: SAOS
  position_gain_per_s: [1.0, 1.0, 1.0]
  speed_gain_per_s: [1.2, 1.5, 1.2]
  climb_speed_max_mps: 4.0
  descent_speed_max_mps: 4.0
  accel_up_max_mps2: 4.5          # MIN_ACC_SP -4.5 (NED: negative is up)
  accel_down_max_mps2: 4.0        # MAX_ACC_SP
  accel_horizontal_base_mps2: 3.0
  accel_horizontal_per_airspeed_mps2: 5.0
  cruise_airspeed_mps: 12.0
  accel_error_horizontal_max_mps2: 6.0
  accel_error_vertical_max_mps2: 9.0
  filter_cutoff_hz: 5.0
  max_bank_deg: 30
  pitch_min_deg: -30
  pitch_max_deg: 15
  critical_aoa_deg: 12.0          # the simulated wing's stall (14.0 deg) less the vane's largest error, 2.1 deg
                                  # (paper §III-A); the original's SOARING_CRITICAL_AOA 0.25 rad was set for
                                  # the real aircraft, above its own fitted stall (11.8 deg)
  aoa_model_min_rad: -0.51
  aoa_model_max_rad: 0.34         # SOARING_MAX_AOA (default)
  vane_min_airspeed_mps: 6.3
  aoa_limit_min_airspeed_mps: 7.0
  wls:
    gamma: 1000.0
    wv: [1.0, 1.0, 3.0]
    wu: [1.0, 1.0, 1.0]
    reduced_wv: [1.0, 1.0]
    reduced_wu: [1.0, 1.0]
  switching:
    reduced_axes: yz
    release_margin_mps2: 0.0
    min_hold_s: 0.0
  research:
    allocation_frame: ned
    anchor_thrust_bounds: false
    anchor_active_set: false
    anchor_thrust_from_pitch: false
    anchor_unit_mass: false
