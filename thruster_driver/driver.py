"""The driver layer in front of the robot (pure logic; thesis 2.4.2).

`Driver` turns the controller's desired thrust [N], joint torques [Nm] and joint references [rad] into what
the robot is sent:

- thrust → command in ±100 by the linear map (`mapping.force_to_command`), joint torques clamped to the limit,
  joint references passed through (position-mode joints of the 2016 robot);
- a desired message with a non-finite value, a wrong length or a stamp in the future is rejected and
  counted; the last good desired is held (and keeps ageing, so the watchdog still runs);
- the watchdog zeroes thrust and joint torque when the latest good desired is older than the timeout, and
  re-arms when fresh desired commands return (joint references are held: the 2016 joints keep their shape);
- disarmed → zero thrust and zero joint torque (references held as well);
- with `latch` (the node sets it in real time), a watchdog trip while armed also disarms: thrust stays zero
  when fresh commands return, until `arm` (the operator re-arms); `latched` says so.

Before the first desired is accepted the age counts from the first `output` call (as if a zero command had
arrived then), so the watchdog is tripped from the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import DriverConfig
from .mapping import F_MAX_2020_N, TORQUE_LIMIT_2020_NM, clamped, commands, positive
from .watchdog import Watchdog

FUTURE_TOLERANCE_S = 1e-6
"""A desired stamped later than the driver's now by more than this is rejected (lockstep stamps equal the
tick's time up to float rounding; real-time stamps are the publisher's CLOCK_MONOTONIC, never ahead)."""
_ALL_FLOATS = {float}  # the set of element types of a list of plain floats (the fast path's check)


@dataclass(frozen=True)
class DriverOutput:
    thruster_command: np.ndarray  # (m,) in [-100, 100]
    joint_torque: np.ndarray  # (nq,) [Nm]
    joint_reference: np.ndarray  # (nq,) [rad]
    armed: bool
    watchdog: bool  # True when the watchdog zeroed the output
    desired_age_s: float
    event: str  # the watchdog's transition on this output: "tripped" | "rearmed" | ""


class Driver:
    """Mutable driver state beside its immutable DriverConfig."""

    def __init__(
        self, config: DriverConfig, m: int, nq: int, f_max=None, torque_limit=None, latch: bool = False
    ):
        if m < 1 or nq < 0:
            raise ValueError(f"Driver: expected m >= 1 thrusters and nq >= 0 joints, got m={m}, nq={nq}")
        self.config = config
        self.m, self.nq = int(m), int(nq)
        f = config.f_max_n if config.f_max_n is not None else (F_MAX_2020_N if f_max is None else f_max)
        self.f_max = np.broadcast_to(np.asarray(f, dtype=float), (self.m,)).copy()
        lim = config.torque_limit_nm
        self.torque_limit = float(
            lim if lim is not None else (TORQUE_LIMIT_2020_NM if torque_limit is None else torque_limit)
        )
        # checked once here (force_to_command and clamp_torque would refuse them with these errors)
        self._f_max = positive("f_max", self.f_max).tolist()
        positive("torque limit", self.torque_limit)
        self.watchdog = Watchdog(config.watchdog_timeout_s)
        self.armed = bool(config.armed_on_start)
        self.latch = bool(latch)
        self.latched = False
        self.accepted = 0
        self.rejected = 0
        self.last_rejection = ""
        self._reference = [0.0] * self.nq
        self._command, self._torque_cmd = [0.0] * self.m, [0.0] * self.nq
        self._t_desired: float | None = None
        self._t_first: float | None = None

    def arm(self) -> None:
        self.armed = True
        self.latched = False

    def disarm(self) -> None:
        self.armed = False

    def _checked(self, thrust, joint_torque, joint_reference) -> tuple[list, list, list] | str:
        """The three as lists of finite floats of the right lengths, or the problem. One check for the common
        case (lists of floats, as decoded from the bus); the detailed one, which names the first value at
        fault, otherwise."""
        m, nq = self.m, self.nq
        if (
            type(thrust) is list
            and type(joint_torque) is list
            and type(joint_reference) is list
            and len(thrust) == m
            and len(joint_torque) == nq
            and len(joint_reference) == nq
        ):
            values = thrust + joint_torque + joint_reference
            if {*map(type, values)} == _ALL_FLOATS and math.isfinite(sum(values)):
                return thrust, joint_torque, joint_reference.copy()  # the first two are mapped into new lists
        arrays = []
        for name, value, n in (
            ("thrust", thrust, self.m),
            ("joint_torque", joint_torque, self.nq),
            ("joint_reference", joint_reference, self.nq),
        ):
            a = np.asarray(value, dtype=float)
            if a.shape != (n,):
                return f"{name}: expected {n} values, got shape {a.shape}"
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                return f"{name}[{int(bad[0])}] is not finite ({a[bad[0]]!r})"
            arrays.append(a.tolist())
        return tuple(arrays)

    def accept(self, t: float, thrust, joint_torque, joint_reference, now: float | None = None) -> bool:
        """Take a desired command stamped t [s]; False (rejected, counted, reason kept) if bad, or, given
        the driver's `now` [s], stamped more than FUTURE_TOLERANCE_S after it (a future stamp would make the
        command look fresh for as long as its lead and so hold off the watchdog)."""
        if now is not None and not float(t) <= float(now) + FUTURE_TOLERANCE_S:
            self.rejected += 1
            self.last_rejection = f"stamped {float(t) - float(now):.6f} s in the future"
            return False
        checked = self._checked(thrust, joint_torque, joint_reference)
        if type(checked) is str:
            self.rejected += 1
            self.last_rejection = checked
            return False
        thrust, torque, self._reference = checked
        self._command = commands(thrust, self._f_max)  # mapped once, sent while it is live
        self._torque_cmd = clamped(torque, self.torque_limit)
        self._t_desired = float(t)
        self.accepted += 1
        return True

    def step(self, t: float) -> tuple[list[float], list[float], list[float], bool, float, str]:
        """What is sent to the robot at t [s] (module docstring) as (thruster_command, joint_torque,
        joint_reference, watchdog, desired_age_s, event), plain lists of their own: `output` without the
        numpy arrays (the node's per-tick path)."""
        if self._t_first is None:
            self._t_first = float(t)
        since = self._t_desired if self._t_desired is not None else self._t_first
        age = max(float(t) - since, 0.0)
        stale = self.watchdog.check(age if self._t_desired is not None else None)
        if stale and self.latch and self.armed and self.watchdog.event == "tripped":
            self.armed, self.latched = False, True
        if self.armed and not stale:
            command, torque = self._command.copy(), self._torque_cmd.copy()
        else:
            command, torque = [0.0] * self.m, [0.0] * self.nq
        return command, torque, self._reference.copy(), bool(stale), age, self.watchdog.event

    def output(self, t: float) -> DriverOutput:
        """What is sent to the robot at t [s] (see the module docstring)."""
        command, torque, reference, stale, age, event = self.step(t)
        return DriverOutput(
            np.array(command), np.array(torque), np.array(reference), self.armed, stale, age, event
        )
