description: x
change: []
