description: x
changes:
  - key: sweep.references
    value: 0
    source: the paper
