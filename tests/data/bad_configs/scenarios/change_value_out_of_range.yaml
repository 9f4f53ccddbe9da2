description: x
changes:
  - key: wind.ojf_ramp.speed_mps
    value: -3
    source: a paper
