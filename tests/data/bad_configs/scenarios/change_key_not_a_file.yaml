description: x
changes:
  - key: controller.rate_hz
    value: 9
    source: a paper
