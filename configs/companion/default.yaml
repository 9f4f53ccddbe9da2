# The companion `saos run` flies by default: against `saos sitl` (or PX4 SITL) on this machine, listening
# where its offboard link sends. For a real autopilot change link.connection (e.g. "/dev/ttyAMA0" with
# link.baud; ports and connection strings for PX4 and ArduPilot SITL: docs/runtime.md).
# Every key with its meaning and range: `saos run --params`.
aircraft: eclipson_c
reference_ned_m: [1.1, 0.0, -2.8]   # on the crest of the zero-throttle arc in the bundled tunnel field
heading_deg: 0.0
link:
  connection: udpin:127.0.0.1:14540
  source_system: 1
  source_component: 191
  autopilot_system: 1
  autopilot_component: 1
safety:
  telemetry_timeout_s: 0.1
  pose_timeout_s: 0.1
  flight_box_ned_m: [-1.5, 2.5, -1.2, 1.2, -3.8, -0.8]
  failsafe_action: stop
engage:
  mode: auto
switch:
  rc_channel: 6
  rc_low_preset: BASE
  rc_high_preset: SAOS
live:                              # saos run --live: the Foxglove view (docs/live.md)
  scene: ojf_ramp-eclipson_c       # the bundled tunnel field's soaring region for this aircraft
