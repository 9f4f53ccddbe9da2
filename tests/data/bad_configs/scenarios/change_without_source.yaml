description: x
changes:
  - key: wind.ojf_ramp.speed_mps
    value: 9.2
