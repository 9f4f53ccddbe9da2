description: x
changes:
  - key: sweep.referencez
    value: 10
    source: the paper
