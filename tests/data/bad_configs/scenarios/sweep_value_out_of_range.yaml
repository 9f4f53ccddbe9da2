description: x
sweep:
  references: 0
