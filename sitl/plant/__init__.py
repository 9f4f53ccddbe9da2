"""The simulated aircraft: its file (``config``), its wing (``aero``), the point mass, hover trim."""
