description: x
sweep: 12
