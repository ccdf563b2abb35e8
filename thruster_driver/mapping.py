"""The driver's force ↔ command map and limits (thesis 2.4.2).

The 2020 rig used current control: the command sent to a thruster, a number in ±100, was proportional to the
motor current (±23 A) and, by the driver's *linear* assumption, to the force (≈ ±60 N):

    u = clip(100 · f / f_max, −100, 100)

The plant's true map is not linear (plant_emulator.actuators); the driver does not know that, as in the lab.
Joint torques are clamped to ±16 Nm (2020, thesis 2.2.2).

`force_to_command`/`clamp_torque` take and give numpy arrays (any shape, checked); `commands`/`clamped` are
the same maps on plain lists of floats already checked by the caller (the driver's per-tick path: one Python
loop over 12 or 8 numbers instead of a dozen numpy calls), equal to them bit for bit (tested).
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


def positive(name: str, value) -> np.ndarray:
    """`value` as a float array, ValueError naming `name` unless every entry is finite and > 0."""
    a = _finite(name, value)
    if np.any(a <= 0.0):
        raise ValueError(f"{name}: must be > 0, got {np.atleast_1d(a).tolist()}")
    return a


def force_to_command(f, f_max=F_MAX_2020_N) -> np.ndarray:
    """Thruster command(s) in [−100, 100] for desired force(s) f [N]; f_max scalar or per thruster."""
    return np.clip(
        COMMAND_LIMIT * _finite("desired thrust", f) / positive("f_max", f_max), -COMMAND_LIMIT, COMMAND_LIMIT
    )


def command_to_force(u, f_max=F_MAX_2020_N) -> np.ndarray:
    """The force [N] the driver *believes* a command gives (the inverse of its linear map)."""
    u = np.clip(_finite("thruster command", u), -COMMAND_LIMIT, COMMAND_LIMIT)
    return u / COMMAND_LIMIT * positive("f_max", f_max)


def clamp_torque(tau, limit=TORQUE_LIMIT_2020_NM) -> np.ndarray:
    """Joint torque(s) [Nm] clamped to ±limit."""
    lim = positive("torque limit", limit)
    return np.clip(_finite("desired joint torque", tau), -lim, lim)


def commands(f: list[float], f_max: list[float]) -> list[float]:
    """`force_to_command` on lists: f finite, f_max > 0 per thruster (the caller checked both)."""
    lim = COMMAND_LIMIT
    return [
        u if -lim <= (u := lim * x / m) <= lim else (lim if u > 0.0 else -lim)
        for x, m in zip(f, f_max, strict=True)
    ]


def clamped(tau: list[float], limit: float) -> list[float]:
    """`clamp_torque` on a list: tau finite, limit > 0 (the caller checked both)."""
    return [x if -limit <= x <= limit else (limit if x > 0.0 else -limit) for x in tau]
