"""The controller's name for `vehicle.so3`, the one SO(3) / quaternion module every package shares (the
controller's own modules import vehicle.so3 directly)."""

from vehicle.so3 import *  # noqa: F403
