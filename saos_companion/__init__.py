"""SAOS companion: the switched INDI soaring controller next to a PX4/ArduPilot autopilot."""

__version__ = "0.1.0"
