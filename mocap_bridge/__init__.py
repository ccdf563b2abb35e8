"""Mocap bridge: Qualisys-like measurement model (thesis 2.3.2, 2.4.2)."""
