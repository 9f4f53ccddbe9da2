# The simulated autopilot `saos sitl` runs (every key: `saos sitl params`).
flavour: px4                 # or ardupilot
aircraft: eclipson_c
wind: ojf_ramp
start_ned_m: [1.1, 0.0, -2.8]   # on the crest of the Eclipson's zero-throttle arc at 10.5 m/s
plant_rate_hz: 300
link:                        # PX4 SITL's ports: the vehicle sends first and answers whoever talks back
  bind_host: 127.0.0.1
  remote_host: 127.0.0.1
  companion_port: 14540      # offboard stream goes here: saos run listens (udpin:127.0.0.1:14540)
  companion_local_port: 14580
  gcs_port: 14550            # ground-station stream goes here: QGroundControl, MAVProxy, MAVSDK listen
  gcs_local_port: 18570
  system_id: 1
