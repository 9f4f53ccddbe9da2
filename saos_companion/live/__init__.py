"""The live view: the flight's channels and its 3D scene to Foxglove over WebSocket (docs/live.md)."""
