"""Thruster driver: force to command map, limits, watchdog (thesis 2.4.2)."""
