"""Plant emulator: the robot and the water (thesis Ch. 2, DESIGN §4-5)."""
