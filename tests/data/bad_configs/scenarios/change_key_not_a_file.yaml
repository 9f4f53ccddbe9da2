description: x
changes:
  - key: sweep.references
    value: 9
    source: a paper
