description: x
changes:
  - key: plant.propulsion.thrust_maximum_n
    value: 7.9
    source: a datasheet
