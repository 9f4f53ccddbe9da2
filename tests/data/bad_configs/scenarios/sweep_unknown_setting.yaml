description: x
sweep:
  referencez: 10
