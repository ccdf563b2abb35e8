"""Actuator models of the plant: thrusters and joints as the lab had them (thesis 2.3.1, 2.4.2).

Thruster (2020): the driver sends a command u in [-100, 100] that sets the motor current i = 0.23·u A
(±23 A, thesis 2.4.2). Thrust follows the current through the plant's *true* map, which is not the driver's
linear assumption (the thesis: "we were not necessarily obtaining the forces we were asking for"):

    s = max(|u| - u_dz, 0) / (100 - u_dz)                        normalised effort beyond the dead zone
    f_ss(u) = sign(u) · r(u) · F_max · g(s),   r = 1 forward, reverse_ratio backward
    g(s) = tanh(k·s) / tanh(k)   (k = saturation_gain; g(s) = s when k = 0)

so g(0) = 0, g(1) = 1 (full forward command gives F_max), and g flattens near full command (saturation). The
thrust then lags the steady map through a first-order lag, T df/dt = f_ss(u) - f, discretized exactly for a
command held over the step: f(t+dt) = f_ss + (f(t) - f_ss)·exp(-dt/T).

The ideal profile (the thesis's simulations) is linear and instantaneous: f = u/100 · F_max.

Joints (2020): torque command clamped to ±16 Nm, an optional dead zone and a pure delay (the thesis
blames these for the joints' square oscillations, Section 6.3.2). Joints (2016): an internal P position
controller on the commanded angle (Section 2.3.1), torque-limited; the plant calls `joint_servo_torque`
inside its ODE right-hand side. Commands beyond the limits are clamped (that is what the hardware does);
non-finite or wrongly shaped inputs raise ValueError.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

COMMAND_LIMIT = 100.0


def _finite_vector(name: str, value, n: int | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1) if n in (None, 1) else a
    if a.ndim != 1 or (n is not None and a.shape[0] != n):
        raise ValueError(f"{name}: expected shape ({n if n is not None else 'm'},), got {np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite value in {a.tolist()}")
    return a


def _positive_step(dt: float) -> float:
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: expected a finite step > 0 s, got {dt!r}")
    return float(dt)


@dataclass(frozen=True)
class ThrusterParams:
    """One thruster's true characteristic. Immutable; shared by every thruster of a bank."""

    max_thrust_n: float = 60.0  # forward thrust at full command (2020 ≈ 60 N, 2016 ≈ 50 N; thesis 2.2)
    amps_per_command: float = 0.23  # motor current per command unit: ±100 ↔ ±23 A (thesis 2.4.2)
    dead_zone_command: float = 4.0  # |u| below this gives no thrust
    reverse_ratio: float = 0.75  # reverse thrust / forward thrust at the same |u|
    saturation_gain: float = 1.2  # k in tanh(k s)/tanh(k); 0 = linear beyond the dead zone
    tau_s: float = 0.1  # first-order lag time constant [s]; 0 = instantaneous
    ideal: bool = False  # True: linear and instantaneous, the other shape parameters are ignored

    def __post_init__(self):
        checks = {
            "max_thrust_n": self.max_thrust_n > 0.0,
            "amps_per_command": self.amps_per_command > 0.0,
            "dead_zone_command": 0.0 <= self.dead_zone_command < COMMAND_LIMIT,
            "reverse_ratio": 0.0 < self.reverse_ratio <= 1.5,
            "saturation_gain": self.saturation_gain >= 0.0,
            "tau_s": self.tau_s >= 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"ThrusterParams.{name}: out of range, got {value!r}")

    @classmethod
    def ideal_profile(cls, **overrides) -> ThrusterParams:
        """The thesis's simulations: thrust = command/100 · max, no dead zone, no lag."""
        base = dict(dead_zone_command=0.0, reverse_ratio=1.0, saturation_gain=0.0, tau_s=0.0, ideal=True)
        return cls(**{**base, **overrides})

    @classmethod
    def lab(cls, **overrides) -> ThrusterParams:
        """The lab thruster: dead zone, weaker reverse, saturation, 0.1 s lag (our reconstruction).

        The 2016 variant is ``ThrusterParams.lab(max_thrust_n=50.0)``."""
        return cls(**{**dataclasses.asdict(cls()), "ideal": False, **overrides})

    def current(self, command) -> np.ndarray:
        """Motor current [A] for a command (clamped to ±100): i = amps_per_command · u (thesis 2.4.2)."""
        u = np.clip(np.asarray(command, dtype=float), -COMMAND_LIMIT, COMMAND_LIMIT)
        return self.amps_per_command * u


class _IdealOnClass:
    """`ideal` is a field (the flag, on instances) and the team's constructor `ThrusterParams.ideal()`.

    A frozen dataclass keeps its fields in the instance __dict__, which shadows this non-data descriptor, so
    `params.ideal` is the bool and `ThrusterParams.ideal(...)` is `ideal_profile(...)`."""

    def __get__(self, obj, objtype=None):
        return objtype.ideal_profile if obj is None else obj.__dict__["ideal"]


ThrusterParams.ideal = _IdealOnClass()  # type: ignore[assignment]


def thrust_map(command, params: ThrusterParams | None = None) -> np.ndarray:
    """Steady thrust [N] for command(s) u (vectorized); commands clamped to ±100 (module docstring)."""
    p = params if params is not None else ThrusterParams()
    u = np.asarray(command, dtype=float)
    if not np.all(np.isfinite(u)):
        raise ValueError(f"thruster command: non-finite value in {np.atleast_1d(u).tolist()}")
    return _steady_thrust(np.clip(u, -COMMAND_LIMIT, COMMAND_LIMIT), p)


def _steady_thrust(u: np.ndarray, p: ThrusterParams) -> np.ndarray:
    """thrust_map on commands already finite and within ±100 (the plant's step checked and clipped them)."""
    if p.ideal:
        return u / COMMAND_LIMIT * p.max_thrust_n
    # The map is written on the current i = a·u; in command units it reads the same (a cancels).
    s = np.maximum(np.abs(u) - p.dead_zone_command, 0.0) / (COMMAND_LIMIT - p.dead_zone_command)
    k = p.saturation_gain
    g = np.tanh(k * s) / math.tanh(k) if k > 1e-9 else s
    ratio = np.where(u < 0.0, p.reverse_ratio, 1.0)
    return np.sign(u) * ratio * p.max_thrust_n * g


class ThrusterBank:
    """m thrusters with one true characteristic and their lag states (mutable state beside the params)."""

    def __init__(self, params: ThrusterParams, m: int):
        if not isinstance(m, (int, np.integer)) or m < 1:
            raise ValueError(f"ThrusterBank.m: expected a positive thruster count, got {m!r}")
        self.params = params
        self.m = int(m)
        self.thrust = np.zeros(self.m)

    def reset(self, thrust=None) -> None:
        """Zero thrust (or the given thrust, e.g. a steady state) on every thruster."""
        self.thrust = np.zeros(self.m) if thrust is None else _finite_vector("thrust", thrust, self.m).copy()

    def step(self, command, dt: float) -> np.ndarray:
        """Advance the thrust over dt with the command held; return the thrust (m,) [N] at the step's end.

        Exact discretization of T ḟ = f_ss(u) − f for constant u over the step (module docstring)."""
        u = _finite_vector("thruster command", command, self.m)
        return self.advance(np.clip(u, -COMMAND_LIMIT, COMMAND_LIMIT), _positive_step(dt)).copy()

    def advance(self, u: np.ndarray, dt: float) -> np.ndarray:
        """`step` for commands already finite, of shape (m,) and within ±100, and dt > 0 (the plant's step
        checks them once); returns the thrust array itself (do not modify it)."""
        target = _steady_thrust(u, self.params)
        tau = self.params.tau_s
        if self.params.ideal or tau <= 0.0:
            self.thrust = target
        else:
            self.thrust = target + (self.thrust - target) * math.exp(-dt / tau)
        return self.thrust


@dataclass(frozen=True)
class JointParams:
    """2020 torque-controlled joint: limit, dead zone, pure delay (thesis 2.2.2, 6.3.2)."""

    torque_limit_nm: float = 16.0
    dead_zone_nm: float = 0.0  # |τ| below this gives nothing; above, τ − sign(τ)·dead_zone (continuous)
    delay_s: float = 0.0  # pure transport delay of the torque command

    def __post_init__(self):
        for name in ("torque_limit_nm", "dead_zone_nm", "delay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"JointParams.{name}: expected a finite value >= 0, got {value!r}")
        if self.torque_limit_nm <= 0.0:
            raise ValueError(f"JointParams.torque_limit_nm: expected > 0, got {self.torque_limit_nm!r}")

    @classmethod
    def ideal(cls, **overrides) -> JointParams:
        return cls(**{"dead_zone_nm": 0.0, "delay_s": 0.0, **overrides})

    @classmethod
    def lab(cls, **overrides) -> JointParams:
        """Our reconstruction of the lab joint: 0.3 Nm dead zone, 20 ms delay (the thesis gives none)."""
        return cls(**{"dead_zone_nm": 0.3, "delay_s": 0.02, **overrides})


class JointTorqueActuator:
    """n torque joints: dead zone, clamp to ±limit, then a pure delay line (zero-order hold)."""

    def __init__(self, params: JointParams, n: int):
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"JointTorqueActuator.n: expected a positive joint count, got {n!r}")
        self.params = params
        self.n = int(n)
        self.reset()

    def reset(self) -> None:
        self.t = 0.0
        self._line: deque[tuple[float, np.ndarray]] = deque()
        self.applied = np.zeros(self.n)

    def shape(self, torque_cmd) -> np.ndarray:
        """Dead zone then clamp, without delay (what the joint does to a command once it arrives)."""
        return self._shape(_finite_vector("joint torque command", torque_cmd, self.n))

    def _shape(self, tau: np.ndarray) -> np.ndarray:
        dz = self.params.dead_zone_nm
        out = np.sign(tau) * np.maximum(np.abs(tau) - dz, 0.0)
        lim = self.params.torque_limit_nm
        return np.minimum(np.maximum(out, -lim), lim)

    def step(self, torque_cmd, dt: float) -> np.ndarray:
        """Applied torque (n,) [Nm] over [t, t+dt): the shaped command issued at or before t − delay."""
        shaped = self.shape(torque_cmd)
        return self._advance(shaped, _positive_step(dt)).copy()

    def advance(self, torque_cmd: np.ndarray, dt: float) -> np.ndarray:
        """`step` for a command already finite and of shape (n,), and dt > 0 (the plant's step checks them
        once); returns the applied array itself (do not modify it)."""
        return self._advance(self._shape(torque_cmd), dt)

    def _advance(self, shaped: np.ndarray, dt: float) -> np.ndarray:
        delay = self.params.delay_s
        if delay <= 0.0:
            self.applied = shaped
        else:
            self._line.append((self.t, shaped))
            due = self.t - delay + 1e-12  # tolerance for float accumulation of t
            while len(self._line) > 1 and self._line[1][0] <= due:
                self._line.popleft()
            head_t, head = self._line[0]
            self.applied = head.copy() if head_t <= due else np.zeros(self.n)
        self.t += dt
        return self.applied


@dataclass(frozen=True)
class ServoParams:
    """2016 internal joint position controller: τ = clip(kp (q_ref − q) − kd q̇, ±limit) (thesis 2.3.1).

    The thesis says only "a P-controller"; kp, kd and the limit are our reconstruction. The small kd
    stands for the motor's own damping."""

    kp: float = 40.0  # [Nm/rad]
    kd: float = 8.0  # [Nm s/rad]
    torque_limit_nm: float = 16.0

    def __post_init__(self):
        for name in ("kp", "kd", "torque_limit_nm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"ServoParams.{name}: expected a finite value >= 0, got {value!r}")
        if self.torque_limit_nm <= 0.0:
            raise ValueError(f"ServoParams.torque_limit_nm: expected > 0, got {self.torque_limit_nm!r}")

    @classmethod
    def ideal(cls, **overrides) -> ServoParams:
        return cls(**overrides)

    @classmethod
    def lab(cls, **overrides) -> ServoParams:
        return cls(**overrides)


def joint_servo_torque(q_ref, q, qdot, params: ServoParams) -> np.ndarray:
    """Torque (n,) [Nm] of the 2016 internal P(D) joint controller; call it inside the ODE right-hand side."""
    q = np.asarray(q, dtype=float)
    n = q.shape[0] if q.ndim == 1 else None
    qr = _finite_vector("joint reference", q_ref, n)
    q = _finite_vector("joint angle", q, qr.shape[0])
    qd = _finite_vector("joint rate", qdot, qr.shape[0])
    return servo_torque(qr, q, qd, params)


def servo_torque(q_ref: np.ndarray, q: np.ndarray, qdot: np.ndarray, params: ServoParams) -> np.ndarray:
    """joint_servo_torque on arrays already finite and of one shape (the plant's right-hand side)."""
    lim = params.torque_limit_nm
    return np.minimum(np.maximum(params.kp * (q_ref - q) - params.kd * qdot, -lim), lim)
