"""The simulator side: wind fields, aircraft plants, sensors, the simulated autopilot, batch runs.

It may import ``saos_companion`` (the batch sweep runs the real controller); the companion never
imports this package except lazily inside the CLI command that starts it. The physics arrives with
the SITL issue; until then ``saos example`` flies the controller against a minimal point mass.
"""
