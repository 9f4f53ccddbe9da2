"""The simulated autopilot (``saos sitl``): the SITL plant behind MAVLink, like PX4 or ArduPlane."""
