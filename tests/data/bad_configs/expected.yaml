# Malformed configuration files, one problem each, and what `saos` must say about them
# (tests/test_config_corpus.py). Every file is read by the command for its folder:
#
#   aircraft/   saos config check FILE
#   companion/  saos run --config FILE --duration 0 ...        (stops at the config error, before the link opens)
#   sitl/       saos sitl --config FILE --duration 0 --quiet    (stops before the UDP ports open)
#   plant/      saos sitl map --aircraft FILE --wind ojf_ramp
#   wind/       saos sitl map --aircraft eclipson_c --wind FILE
#   scenarios/  saos sweep --scenario FILE --refs 1 --duration 1 --no-plots ...
#
# and must exit 2 with exactly one line on stderr (no traceback, no "internal error"):
#
#   key given:   "<FILE>: <key>: <message>"   key: the dotted key as the user spells it (max_bank_deg),
#                                              <top> for the whole document
#   no key:      "<FILE>: <message>"          a problem of the whole file (not YAML, not readable)
#
# says: words the message must contain. xfail: the case fails today; why and where the fix belongs
# (a strict xfail: once fixed, the marker must go). Not in the corpus, made by the test instead: a
# missing file, an unreadable file (chmod 000), and an empty file (accepted: all defaults).

aircraft:
  # --- not YAML, not text, not a mapping ---
  not_yaml_unclosed_bracket.yaml: {says: "not valid YAML (line 5, column 1)"}
  not_yaml_tab_indentation.yaml: {says: "not valid YAML (line 2, column 1)"}
  not_yaml_prose.yaml: {says: "not valid YAML (line 1, column 58): mapping values are not allowed here"}
  not_yaml_two_documents.yaml: {says: "not valid YAML (line 3, column 1): but found another document"}
  unhashable_key.yaml: {says: "not valid YAML (line 2, column 5): found unhashable key"}
  binary_garbage.yaml: {says: "cannot read: not UTF-8 text (byte 0x89 on line 1)"}
  binary_control_characters.yaml: {says: "not valid YAML: unacceptable character #x0000"}
  non_utf8_latin1_comment.yaml: {says: "cannot read: not UTF-8 text (byte 0xfc on line 1)"}
  is_a_directory.yaml: {says: "cannot read: is a directory, not a file"}
  deeply_nested_lists.yaml: {says: "not valid YAML: nested too deeply"}
  deeply_nested_mappings.yaml: {says: "not valid YAML: nested too deeply"}
  top_level_list.yaml: {key: <top>, says: "expected a mapping, got list"}
  top_level_scalar.yaml: {key: <top>, says: "expected a mapping, got str"}
  top_level_number.yaml: {key: <top>, says: "expected a mapping, got float"}
  # --- unknown keys ---
  typo_top_level_key.yaml: {key: airfrme, says: "unknown key (did you mean airframe?)"}
  typo_nested_key.yaml: {key: controller.wls.gama, says: "unknown key (did you mean gamma?)"}
  typo_unit_suffix.yaml: {key: controller.max_bank_degs, says: "unknown key (did you mean max_bank_deg?)"}
  typo_wrong_section.yaml: {key: airframe.rate_hz, says: "unknown key"}
  non_string_key.yaml: {key: controller.100, says: "unknown key"}
  yaml_alias_bomb.yaml: {key: lol, says: "unknown key"}           # a billion laughs, never expanded
  # --- wrong types ---
  string_for_number.yaml: {key: airframe.mass_kg, says: "expected a number, got '0.716 kg'"}
  quoted_number.yaml: {key: airframe.mass_kg, says: "expected a number, got '0.716'"}
  null_for_number.yaml: {key: airframe.mass_kg, says: "expected a number, got None"}
  bool_for_number.yaml: {key: controller.rate_hz, says: "expected a number, got True"}
  number_for_bool.yaml: {key: controller.search.enabled, says: "expected true or false, got 1"}
  string_for_bool.yaml: {key: controller.research.anchor_active_set, says: "expected true or false, got 'true'"}
  number_for_string.yaml: {key: airframe.name, says: "expected a string, got 1500"}
  list_for_scalar.yaml: {key: airframe.mass_kg, says: "expected a number, got [0.716]"}
  dict_for_scalar.yaml: {key: airframe.name, says: "expected a string, got {"}
  float_for_integer.yaml: {key: controller.search.max_steps, says: "expected an integer, got 2.5"}
  tuple_too_short.yaml: {key: controller.position_gain_per_s, says: "expected a list of 3 numbers"}
  tuple_too_long.yaml: {key: controller.wls.reduced_wu, says: "expected a list of 2 numbers"}
  tuple_as_scalar.yaml: {key: controller.speed_gain_per_s, says: "expected a list of 3 numbers, got 1.2"}
  tuple_as_mapping.yaml: {key: controller.position_gain_per_s, says: "expected a list of 3 numbers, got {"}
  tuple_item_not_number.yaml: {key: controller.wls.wv, says: "item 1: expected a number, got 'one'"}
  tuple_item_out_of_range.yaml: {key: controller.speed_gain_per_s, says: "item 1: 25.0 is out of range [0, 20]"}
  section_as_scalar.yaml: {key: controller, says: "expected a mapping, got int"}
  section_as_list.yaml: {key: controller.wls, says: "expected a mapping, got list"}
  section_as_bool.yaml: {key: controller.search, says: "expected a mapping, got bool"}   # search: off
  # --- not finite, too large ---
  nan.yaml: {key: airframe.mass_kg, says: "expected a finite number, got nan"}
  nan_in_tuple.yaml: {key: controller.wls.wu, says: "item 1: expected a finite number, got nan"}
  inf.yaml: {key: controller.rate_hz, says: "expected a finite number, got inf"}
  negative_inf.yaml: {key: controller.pitch_min_deg, says: "expected a finite number, got -inf"}
  huge_float_1e400.yaml: {key: airframe.wing_area_m2, says: "expected a finite number, got inf"}
  huge_float_with_dot.yaml: {key: airframe.wing_area_m2, says: "expected a finite number, got inf"}
  huge_integer.yaml: {key: airframe.mass_kg, says: "expected a finite number, got 9999"}
  huge_integer_seed.yaml: {key: controller.search.seed, says: "expected a finite number, got 9999"}
  # --- out of range, not among the choices ---
  below_min.yaml: {key: airframe.air_density_kgpm3, says: "0.1 is out of range [0.5, 1.5]"}
  zero_for_exclusive_min.yaml: {key: airframe.mass_kg, says: "0 is out of range (0, inf]"}
  negative_mass.yaml: {key: airframe.mass_kg, says: "-0.716 is out of range (0, inf]"}
  above_max.yaml: {key: controller.max_bank_deg, says: "95 is out of range [1, 80]"}
  above_max_radians.yaml: {key: controller.max_bank_rad, says: "1.5 is out of range [0.0174533, 1.39626]"}
  negative_rate.yaml: {key: controller.rate_hz, says: "-100 is out of range [10, 1000]"}
  negative_timeout.yaml: {key: controller.search.timeout_s, says: "-1 is out of range [1, inf]"}
  choice_not_among_choices.yaml: {key: controller.preset, says: "expected one of BASE, AOS-A"}
  choice_wrong_case.yaml: {key: controller.switching.reduced_axes, says: "expected one of yz, xy, got 'YZ'"}
  # --- given twice ---
  duplicate_top_level_key.yaml: {key: airframe, says: "given twice (lines 1 and 5"}
  duplicate_nested_key.yaml: {key: airframe.mass_kg, says: "given twice (lines 2 and 4"}
  duplicate_deg_and_rad.yaml: {key: controller.max_bank_rad, says: "given twice (also as max_bank_deg)"}
  # --- across fields, referenced files ---
  cross_kink_edges_crossed.yaml: {key: aero.kink_high_deg, says: "must be above kink_low_deg"}
  cross_filter_above_nyquist.yaml: {key: controller.filter_cutoff_hz, says: "must be below half the loop rate"}
  cross_aoa_model_clamp_crossed.yaml: {key: controller.aoa_model_max_deg, says: "must be above aoa_model_min_deg"}
  missing_polar_file.yaml: {key: aero.polar, says: "no_such_polar.csv: polar file not found"}
  polar_missing_column.yaml: {key: aero.polar, says: "no column 'alpha_deg'"}

companion:
  not_yaml_unclosed_quote.yaml: {says: "not valid YAML (line 4, column 1)"}
  top_level_list.yaml: {key: <top>, says: "expected a mapping, got list"}
  typo_top_level_key.yaml: {key: refrence_ned_m, says: "unknown key (did you mean reference_ned_m?)"}
  typo_nested_key.yaml: {key: safety.flight_box_ned, says: "unknown key (did you mean flight_box_ned_m?)"}
  string_for_number.yaml: {key: link.heartbeat_hz, says: "expected a number, got 'fast'"}
  number_for_bool.yaml: {key: link.request_streams, says: "expected true or false, got 0"}
  float_for_integer.yaml: {key: link.baud, says: "expected an integer, got 921600.5"}
  dict_for_scalar.yaml: {key: heading_deg, says: "expected a number, got {"}
  tuple_too_short.yaml: {key: reference_ned_m, says: "expected a list of 3 numbers, got [1.1, 0.0]"}
  nan_in_reference.yaml: {key: reference_ned_m, says: "item 0: expected a finite number, got nan"}
  huge_float_1e400.yaml: {key: safety.airspeed_max_mps, says: "expected a finite number, got inf"}
  above_max.yaml: {key: link.source_system, says: "300 is out of range [1, 255]"}
  below_min.yaml: {key: link.baud, says: "300 is out of range [1200, inf]"}
  negative_rate.yaml: {key: link.heartbeat_hz, says: "-1 is out of range [0.2, 10]"}
  negative_timeout.yaml: {key: safety.pose_timeout_s, says: "-0.1 is out of range [0.005, 5]"}
  timeout_too_long.yaml: {key: safety.telemetry_timeout_s, says: "10 is out of range [0.005, 5]"}
  choice_not_among_choices.yaml: {key: safety.failsafe_action, says: "expected one of stop, hold, got 'land'"}
  choice_loop_trigger.yaml: {key: loop.trigger, says: "expected one of deadline, telemetry, got 'imu'"}
  section_as_scalar.yaml: {key: safety, says: "expected a mapping, got str"}
  duplicate_key.yaml: {key: link.baud, says: "given twice (lines 2 and 4"}
  cross_flight_box_min_above_max.yaml: {key: safety.flight_box_ned_m, says: "each minimum must be below its maximum"}
  cross_reference_outside_box.yaml: {key: reference_ned_m, says: "must lie inside safety.flight_box_ned_m"}
  cross_rc_bands_crossed.yaml: {key: switch.rc_high_min_us, says: "must be above rc_low_max_us"}
  missing_aircraft_file.yaml:
    key: aircraft
    says: no_such_aircraft
  rate_below_aircraft_minimum.yaml:
    key: rate_hz
    says: "5"
  unknown_preset.yaml:
    key: preset
    says: SOAS
  unknown_rc_preset.yaml:
    key: switch.rc_high_preset
    says: SOAS

sitl:
  not_yaml_bad_indentation.yaml: {says: "not valid YAML (line 2, column 11): mapping values are not allowed here"}
  top_level_scalar.yaml: {key: <top>, says: "expected a mapping, got str"}
  typo_top_level_key.yaml: {key: flavor, says: "unknown key (did you mean flavour?)"}
  typo_nested_key.yaml: {key: rates.atitude_hz, says: "unknown key (did you mean attitude_hz?)"}
  string_for_number.yaml: {key: plant_rate_hz, says: "expected a number, got '300 Hz'"}
  tuple_too_long.yaml: {key: faults.pose_dropout_s, says: "expected a list of 2 numbers"}
  inf_in_start.yaml: {key: start_ned_m, says: "item 1: expected a finite number, got inf"}
  above_max_port.yaml: {key: link.gcs_port, says: "70000 is out of range [0, 65535]"}
  above_max_percent.yaml: {key: faults.loss_pct, says: "150 is out of range [0, 100]"}
  below_min_rate.yaml: {key: plant_rate_hz, says: "100 is out of range [250, 2000]"}
  negative_rate.yaml: {key: rates.attitude_hz, says: "-50 is out of range [0, 500]"}
  negative_timeout.yaml: {key: setpoint_timeout_s, says: "-1 is out of range [0, 60]"}
  negative_seed.yaml: {key: seed, says: "-1 is out of range [0, inf]"}
  choice_not_among_choices.yaml: {key: flavour, says: "expected one of px4, ardupilot, got 'arducopter'"}
  choice_transport.yaml: {key: link.companion_transport, says: "expected one of udp, pty, got 'tcp'"}
  section_as_bool.yaml: {key: faults, says: "expected a mapping, got bool"}          # faults: off
  duplicate_key.yaml: {key: flavour, says: "given twice (lines 1 and 3"}
  missing_aircraft_file.yaml:
    key: aircraft
    says: no_such_aircraft
  missing_plant_file.yaml:
    key: plant
    says: no_such_plant
  missing_wind_file.yaml:
    key: wind
    says: no_such_wind
  unknown_start_mode.yaml:
    key: start_mode
    says: HOVER

plant:
  not_yaml_unclosed_brace.yaml: {says: "not valid YAML (line 2, column 1)"}
  top_level_list.yaml: {key: <top>, says: "expected a mapping, got list"}
  typo_top_level_key.yaml: {key: geometery, says: "unknown key (did you mean geometry?)"}
  typo_nested_key.yaml: {key: aero.oswald_efficency, says: "unknown key (did you mean oswald_efficiency?)"}
  string_for_number.yaml: {key: geometry.span_m, says: "expected a number, got '1.10 m'"}
  list_for_scalar.yaml: {key: propulsion.thrust_max_n, says: "expected a number, got [17.2]"}
  tuple_too_short.yaml: {key: geometry.inertia_kgm2, says: "expected a list of 3 numbers"}
  nan.yaml: {key: propulsion.thrust_max_n, says: "expected a finite number, got nan"}
  huge_integer.yaml: {key: geometry.mass_kg, says: "expected a finite number, got 7777"}
  above_max.yaml: {key: aero.oswald_efficiency, says: "1.5 is out of range [0.3, 1]"}
  zero_for_exclusive_min.yaml: {key: propulsion.propeller_drag_fade_throttle, says: "0 is out of range (0, 1]"}
  negative_time_constant.yaml: {key: propulsion.motor_time_constant_s, says: "-0.042 is out of range (0, inf]"}
  negative_latency.yaml: {key: sensors.mocap_latency_s, says: "-0.01 is out of range [0, 0.5]"}
  section_as_bool.yaml: {key: sensors, says: "expected a mapping, got bool"}
  duplicate_key.yaml: {key: geometry.mass_kg, says: "given twice (lines 2 and 3"}
  cross_pitch_limits_equal.yaml: {key: inner_loop.pitch_max_deg, says: "must be above pitch_min_deg"}
  cross_kink_edges_crossed.yaml:
    key: aero.kink_high_deg
    says: must be above kink_low_deg
  missing_polar_file.yaml:
    key: aero.polar
    says: "no_such_polar.csv: polar file not found"

wind:
  not_yaml_colon_in_value.yaml: {says: "not valid YAML (line 4, column 2)"}
  top_level_scalar.yaml: {key: <top>, says: "expected a mapping, got str"}
  typo_top_level_key.yaml: {key: turbulance, says: "unknown key (did you mean turbulence?)"}
  typo_nested_key.yaml: {key: ojf_ramp.speed_mp, says: "unknown key (did you mean speed_mps?)"}
  tuple_too_short.yaml: {key: ojf_ramp.outlet_center_ned_m, says: "expected a list of 3 numbers"}
  nan.yaml: {key: ojf_ramp.speed_mps, says: "expected a finite number, got nan"}
  huge_float_1e400.yaml: {key: ojf_ramp.speed_mps, says: "expected a finite number, got inf"}
  above_max.yaml: {key: ojf_ramp.speed_mps, says: "50 is out of range (0, 40]"}
  above_max_degrees.yaml: {key: ojf_ramp.ramp_angle_deg, says: "75 is out of range [1, 60]"}
  negative_duration.yaml: {key: turbulence.gust_duration_s, says: "-1 is out of range (0, inf]"}
  negative_rate.yaml: {key: turbulence.gust_rate_per_min, says: "-2 is out of range [0, inf]"}
  choice_not_among_choices.yaml: {key: type, says: "expected one of ojf_ramp, grid, got 'cfd'"}
  grid_choice_outside.yaml: {key: grid.outside, says: "expected one of nan, zero, got 'extrapolate'"}
  grid_axis_map_bad_entry.yaml: {key: grid.axis_map, says: "each entry must be one of x, -x, y, -y, z, -z, got ['up']"}
  grid_axis_map_repeated.yaml: {key: grid.axis_map, says: "must use each of x, y, z once"}
  section_as_bool.yaml: {key: turbulence, says: "expected a mapping, got bool"}     # turbulence: off
  duplicate_key.yaml: {key: ojf_ramp.speed_mps, says: "given twice (lines 2 and 4"}
  grid_without_path.yaml: {key: grid.path, says: "a gridded wind needs the path of its NPZ or CSV file"}
  grid_file_missing.yaml:
    key: grid.path
    says: no_such_grid.npz

scenarios:
  not_yaml_unclosed_bracket.yaml: {says: "not valid YAML (line 2, column 6)"}
  top_level_list.yaml: {key: "<top>", says: "expected a mapping, got list"}
  typo_top_level_key.yaml: {key: change, says: "unknown key; expected one of description, changes"}
  sweep_unknown_setting.yaml: {key: changes.0, says: "sweep.referencez: unknown key (did you mean references?)"}
  sweep_value_out_of_range.yaml: {key: changes.0, says: "sweep.references: 0 is out of range"}
  changes_not_a_list.yaml: {key: changes, says: "expected a list of key/value/source entries"}
  change_without_source.yaml: {key: changes.0.source, says: "missing (every change names its key, value and source)"}
  change_with_empty_source.yaml: {key: changes.0.source, says: "expected the physical source of the value"}
  change_typo_key.yaml: {key: changes.0.sorce, says: "unknown key"}
  change_key_not_a_file.yaml: {key: changes.0.key, says: "expected a key starting with sweep., wind., plant., aircraft."}
  change_unknown_key.yaml: {key: changes.0, says: "plant.propulsion.thrust_maximum_n: unknown key"}
  change_value_out_of_range.yaml: {key: changes.0, says: "wind.ojf_ramp.speed_mps: -3 is out of range"}
  change_given_twice.yaml: {key: changes, says: "wind.ojf_ramp.speed_mps: given twice"}
