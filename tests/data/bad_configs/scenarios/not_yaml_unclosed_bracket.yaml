description: [unclosed
sweep: {}
