"""The built-in simulator: wind fields, the aircraft plant and its sensors, batch flights, the sweep.

``sitl`` may import ``saos_companion`` (the simulated flights run the real controller); the
companion never imports ``sitl`` except lazily in the CLI commands that start it.
"""
