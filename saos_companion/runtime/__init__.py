"""The companion runtime: MAVLink link, validated telemetry, supervisor, fixed-rate loop, live view."""
