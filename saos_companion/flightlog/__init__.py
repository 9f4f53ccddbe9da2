"""MCAP flight logs: the background writer, the reader (complete or crashed files), ``saos log``."""
