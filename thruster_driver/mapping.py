"""The driver's force ↔ command map and limits (thesis 2.4.2).

The 2020 rig used current control: the command sent to a thruster, a number in ±100, was proportional to the
motor current (±23 A) and, by the driver's *linear* assumption, to the force (≈ ±60 N):

    u = clip(100 · f / f_max, −100, 100)

The plant's true map is not linear (plant_emulator.actuators); the driver does not know that, as in the lab.
Joint torques are clamped to ±16 Nm (2020, thesis 2.2.2).
"""

from __future__ import annotations

import numpy as np

COMMAND_LIMIT = 100.0
F_MAX_2020_N = 60.0
TORQUE_LIMIT_2020_NM = 16.0


def _finite(name: str, value) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite value in {np.atleast_1d(a).tolist()}")
    return a


def _positive(name: str, value) -> np.ndarray:
    a = _finite(name, value)
    if np.any(a <= 0.0):
        raise ValueError(f"{name}: must be > 0, got {np.atleast_1d(a).tolist()}")
    return a


def force_to_command(f, f_max=F_MAX_2020_N) -> np.ndarray:
    """Thruster command(s) in [−100, 100] for desired force(s) f [N]; f_max scalar or per thruster."""
    return np.clip(COMMAND_LIMIT * _finite("desired thrust", f) / _positive("f_max", f_max),
                   -COMMAND_LIMIT, COMMAND_LIMIT)


def command_to_force(u, f_max=F_MAX_2020_N) -> np.ndarray:
    """The force [N] the driver *believes* a command gives (the inverse of its linear map)."""
    u = np.clip(_finite("thruster command", u), -COMMAND_LIMIT, COMMAND_LIMIT)
    return u / COMMAND_LIMIT * _positive("f_max", f_max)


def clamp_torque(tau, limit=TORQUE_LIMIT_2020_NM) -> np.ndarray:
    """Joint torque(s) [Nm] clamped to ±limit."""
    lim = _positive("torque limit", limit)
    return np.clip(_finite("desired joint torque", tau), -lim, lim)
