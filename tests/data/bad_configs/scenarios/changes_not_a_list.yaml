description: x
changes:
  key: wind.ojf_ramp.speed_mps
