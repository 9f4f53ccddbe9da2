# The TU Delft Open Jet Facility with the paper's 32-degree ramp (paper §V-A; the model:
# docs/sitl.md). NED origin on the floor; the jet comes from the north, so the aircraft faces north.
# Every key with its meaning and range: `saos sitl params`.
type: ojf_ramp

ojf_ramp:
  speed_mps: 10.5                  # the paper's Eclipson tunnel flights (its simulation said 7 m/s)
  outlet_center_ned_m: [2.5, 0.0, 0.0]
  axis_heading_deg: 0.0
  jet_width_m: 2.85                # 2.85 m x 2.85 m outlet
  jet_height_m: 2.85
  jet_bottom_m: 0.0
  ramp_foot_m: 0.5                 # estimate; take it from the facility drawing
  ramp_length_m: 2.4               # 3.6 m x 2.4 m ramp, wider than the jet: 2.4 m along the slope
  ramp_angle_deg: 32.0
  ramp_width_m: 3.6
  ramp_edge_width_m: 0.2
  corner_regularisation_m: 0.05
  shear_layer_initial_m: 0.04
  shear_layer_spreading: 13.5      # Goertler sigma of a plane half-jet
  jet_top_deflection: 0.7
  wake_speed_factor: 0.3
  wake_slope: 0.15
  boundary_layer_m: 0.0

turbulence:                        # off: the paper's study used a steady CFD field
  intensity: 0.0
  length_scale_m: 0.5
  gust_rate_per_min: 0.0
  gust_vertical_mps: 0.5
  gust_along_wind_mps: 0.5
  gust_duration_s: 1.0
