"""Reference generation: set-point schedules through the third-order reference filter (thesis 2.3.2, 7.4.1).

Every degree of freedom (3 positions, 3 Euler angles roll/pitch/yaw, nq joints) follows its own piecewise-
constant set-point r(t) through Fossen's third-order low-pass filter

    x_d / r = omega^3 / ((s + omega)(s^2 + 2 zeta omega s + omega^2))

integrated *exactly* (zero-order hold of r, matrix exponential), with the interval split at every set-point
change, so the result does not depend on the tick rate. Its state [x_d, x_d_dot, x_d_ddot] gives position,
velocity and acceleration. The orientation reference is also given as a quaternion [x, y, z, w] and a desired
angular velocity omega_d = E(Theta_d) Theta_d_dot (desired body frame) with its derivative.

Joint patterns (Section 2.3.3, 2.4.3): C-shape (every odd joint at the shape angle, 45 deg in 2016, 55 deg
in the 2020 inspection case), I-shape (all zero), the moving head (q7: 0 -> A -> 0 -> -A, q8: A -> 0 ->
-A -> 0, a set-point change every period, filtered, from pattern_start_s), and the circle of link 9
(q7, q8 offset by A(t) [sin, cos](2 pi t'/period), A(t) ramped in over one period with a C2 quintic so
position, velocity and acceleration stay continuous; our reading of "joints 7 and 8 in a circular motion").

Scenario `[reference]` keys (Schedule.from_mapping; unknown keys raise ConfigError):
    times_s            list of set-point times [s], increasing (default [0.0])
    x_m, y_m, z_m      position set-points [m]: one value (constant) or one per time
    roll_deg, pitch_deg, yaw_deg   Euler (zyx) set-points [deg]: one value or one per time
    q_deg              joint set-points [deg]: one row of nq (constant) or one row per time; overrides shape
    shape              "c_shape" | "i_shape" (joint set-points when q_deg is absent; default "c_shape")
    shape_angle_deg    the C-shape's odd-joint angle [deg] (default 45)
    pattern            "none" | "moving_head" | "circle" (default "none")
    pattern_start_s, pattern_period_s, pattern_amplitude_deg   (defaults 50, 50, 45)
    pattern_joints     the two 1-based joints the pattern moves (default [7, 8])
    omega_rad_s        filter natural frequency [rad/s] (default 0.2), damping  filter damping (default 1.0)
    n_joints           nq (default 8)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from bus.config import ConfigError, field, from_mapping
from vehicle.so3 import euler_rate_inverse, euler_rate_inverse_dot, quaternion_from_euler

Values = float | tuple[float, ...]


@dataclass(frozen=True)
class ReferenceConfig:
    """The scenario's `[reference]` section as written (degrees in *_deg keys); see the module docstring."""

    times_s: tuple[float, ...] = (0.0,)
    x_m: Values = 0.0
    y_m: Values = 0.0
    z_m: Values = -1.0
    roll_deg: Values = 0.0
    pitch_deg: Values = 0.0
    yaw_deg: Values = 0.0
    q_deg: tuple[tuple[float, ...], ...] | tuple[float, ...] | None = None
    shape: str = field("c_shape", choices=("c_shape", "i_shape"))
    shape_angle_deg: float = field(45.0, min=-90.0, max=90.0)
    pattern: str = field("none", choices=("none", "moving_head", "circle"))
    pattern_start_s: float = field(50.0, min=0.0)
    pattern_period_s: float = field(50.0, min=1e-3)
    pattern_amplitude_deg: float = field(45.0, min=0.0, max=90.0)
    pattern_joints: tuple[int, ...] = (7, 8)
    omega_rad_s: Values = 0.2
    damping: float = field(1.0, min=1e-3)
    n_joints: int = field(8, min=0)


def shape_joints(shape: str, nq: int = 8, angle: float = math.radians(45.0)) -> np.ndarray:
    """Joint set-points [rad] of the C-shape (odd joints 1, 3, 5, 7 at `angle`) or the I-shape (zeros)."""
    q = np.zeros(nq)
    if shape == "c_shape":
        q[0::2] = angle
    elif shape != "i_shape":
        raise ValueError(f"shape: unknown {shape!r} (valid: c_shape, i_shape)")
    return q


@dataclass(frozen=True)
class Schedule:
    """Set-points in SI units: values[k] (6 + nq: x, y, z [m], roll, pitch, yaw [rad], q [rad]) from times[k].

    pattern: "none" | "moving_head" | "circle" on the joints `pattern_joints` (0-based here)."""

    times: np.ndarray
    values: np.ndarray
    omega: np.ndarray  # (6 + nq,) filter natural frequency [rad/s]
    damping: float = 1.0
    pattern: str = "none"
    pattern_start: float = 50.0
    pattern_period: float = 50.0
    pattern_amplitude: float = math.radians(45.0)
    pattern_joints: tuple[int, int] = (6, 7)

    def __post_init__(self):
        t, v = np.asarray(self.times, float), np.asarray(self.values, float)
        if t.ndim != 1 or t.size < 1 or not np.isfinite(t).all() or np.any(np.diff(t) <= 0.0):
            raise ValueError(f"times: expected finite, strictly increasing times, got {t.tolist()}")
        if v.ndim != 2 or v.shape[0] != t.size or v.shape[1] < 6 or not np.isfinite(v).all():
            raise ValueError(f"values: expected finite ({t.size}, 6 + nq), got shape {v.shape}")
        om = np.broadcast_to(np.asarray(self.omega, float), (v.shape[1],)).copy()
        if not (np.isfinite(om).all() and np.all(om > 0.0)):
            raise ValueError(f"omega: filter frequencies must be > 0, got {om.tolist()}")
        if not (self.damping > 0.0 and math.isfinite(self.damping)):
            raise ValueError(f"damping: must be > 0, got {self.damping!r}")
        if self.pattern not in ("none", "moving_head", "circle"):
            raise ValueError(f"pattern: unknown {self.pattern!r}")
        nq = v.shape[1] - 6
        if self.pattern != "none" and not all(0 <= j < nq for j in self.pattern_joints):
            raise ValueError(f"pattern_joints: {self.pattern_joints} outside the {nq} joints")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "omega", om)

    @property
    def n(self) -> int:
        return self.values.shape[1]

    @classmethod
    def constant(cls, position, euler, q, omega=0.2, damping=1.0) -> Schedule:
        """One set-point held forever (SI units)."""
        return cls(np.array([0.0]), np.concatenate([position, euler, q])[None, :], omega, damping)

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], prefix: str = "reference") -> Schedule:
        """Build from the scenario's `[reference]` section (keys in the module docstring)."""
        cfg = from_mapping(ReferenceConfig, mapping, prefix)
        return cls.from_config(cfg, prefix)

    @classmethod
    def from_config(cls, cfg: ReferenceConfig, prefix: str = "reference") -> Schedule:
        times = np.asarray(cfg.times_s, float)
        k, nq = times.size, cfg.n_joints
        if k < 1:
            raise ConfigError(f"{prefix}.times_s", "needs at least one time")

        def column(key: str, value, scale: float) -> np.ndarray:
            arr = np.asarray(value, float) * scale
            if arr.ndim == 0:
                return np.full(k, float(arr))
            if arr.shape != (k,):
                raise ConfigError(f"{prefix}.{key}", f"expected 1 or {k} values, got {arr.size}")
            return arr

        d = math.pi / 180.0
        cols = [
            column("x_m", cfg.x_m, 1.0),
            column("y_m", cfg.y_m, 1.0),
            column("z_m", cfg.z_m, 1.0),
            column("roll_deg", cfg.roll_deg, d),
            column("pitch_deg", cfg.pitch_deg, d),
            column("yaw_deg", cfg.yaw_deg, d),
        ]
        if cfg.q_deg is None:
            qv = np.tile(shape_joints(cfg.shape, nq, cfg.shape_angle_deg * d), (k, 1))
        else:
            qv = np.asarray(cfg.q_deg, float) * d
            if qv.ndim == 1:
                qv = np.tile(qv, (k, 1))
            if qv.shape != (k, nq):
                raise ConfigError(f"{prefix}.q_deg", f"expected one row of {nq} or {k} rows, got {qv.shape}")
        values = np.column_stack(cols + [qv]) if nq else np.column_stack(cols)
        if len(cfg.pattern_joints) != 2:
            raise ConfigError(f"{prefix}.pattern_joints", "expected two joints")
        joints = tuple(int(j) - 1 for j in cfg.pattern_joints)
        if cfg.pattern != "none" and not all(0 <= j < nq for j in joints):
            raise ConfigError(f"{prefix}.pattern_joints", f"must be in 1..{nq}, got {cfg.pattern_joints}")
        try:
            return cls(
                times,
                values,
                np.asarray(cfg.omega_rad_s, float),
                cfg.damping,
                cfg.pattern,
                cfg.pattern_start_s,
                cfg.pattern_period_s,
                cfg.pattern_amplitude_deg * d,
                joints,
            )
        except ValueError as exc:
            raise ConfigError(prefix, str(exc)) from exc

    # piecewise-constant set-point -----------------------------------------------------------------------

    def setpoint(self, t: float) -> np.ndarray:
        """r(t): the filter input at time t (schedule value, moving-head set-points applied)."""
        k = max(int(np.searchsorted(self.times, t, side="right")) - 1, 0)
        r = self.values[k].copy()
        if self.pattern == "moving_head" and t >= self.pattern_start:
            i = int((t - self.pattern_start) // self.pattern_period) % 4
            a = self.pattern_amplitude
            j7, j8 = self.pattern_joints
            r[6 + j7] = (0.0, a, 0.0, -a)[i]
            r[6 + j8] = (a, 0.0, -a, 0.0)[i]
        return r

    def next_change(self, t: float) -> float:
        """The first set-point change time strictly after t (inf if none)."""
        k = int(np.searchsorted(self.times, t, side="right"))
        nxt = self.times[k] if k < self.times.size else math.inf
        if self.pattern == "moving_head":
            if t < self.pattern_start:
                m = self.pattern_start
            else:
                m = (
                    self.pattern_start
                    + (math.floor((t - self.pattern_start) / self.pattern_period) + 1) * self.pattern_period
                )
            nxt = min(nxt, m)
        return nxt

    def circle_offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offset, rate, acceleration) (2,) added to the pattern joints by the "circle" pattern."""
        z = np.zeros(2)
        if self.pattern != "circle" or t <= self.pattern_start:
            return z, z.copy(), z.copy()
        T, A = self.pattern_period, self.pattern_amplitude
        s = (t - self.pattern_start) / T
        if s < 1.0:  # quintic ramp: a(0) = a'(0) = a''(0) = 0, a(1) = 1, a'(1) = a''(1) = 0
            a = A * (10 * s**3 - 15 * s**4 + 6 * s**5)
            da = A * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
            dda = A * (60 * s - 180 * s**2 + 120 * s**3) / T**2
        else:
            a, da, dda = A, 0.0, 0.0
        w = 2.0 * math.pi / T
        ph = w * (t - self.pattern_start)
        g = np.array([math.sin(ph), math.cos(ph)])
        dg = w * np.array([math.cos(ph), -math.sin(ph)])
        ddg = -w * w * g
        return a * g, da * g + a * dg, dda * g + 2 * da * dg + a * ddg


def filter_matrices(omega: np.ndarray, damping: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over h of the third-order filter, per DOF: (Phi (N,3,3),
    Gamma (N,3)) with s+ = Phi s + Gamma r, s = [x, x_dot, x_ddot]."""
    om = np.asarray(omega, float)
    N = om.size
    big = np.zeros((N, 4, 4))
    big[:, 0, 1] = 1.0
    big[:, 1, 2] = 1.0
    big[:, 2, 0] = -(om**3)
    big[:, 2, 1] = -(2 * damping + 1) * om**2
    big[:, 2, 2] = -(2 * damping + 1) * om
    big[:, 2, 3] = om**3
    e = expm_batch(big * h)
    return e[:, :3, :3].copy(), e[:, :3, 3].copy()


def expm_batch(A: np.ndarray) -> np.ndarray:
    """exp of a stack of small matrices (..., m, m): scaling and squaring with an order-16 Taylor series
    (error ~1e-16 relative). scipy.linalg.expm takes ~20 ms per 4x4 slice here (measured), too slow for a
    control tick that meets a set-point change."""
    norm = float(np.abs(A).sum(axis=-2).max()) if A.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    X = A / (2.0**s)
    eye = np.broadcast_to(np.eye(A.shape[-1]), A.shape)
    out = eye.copy()
    term = eye.copy()
    for k in range(1, 17):
        term = term @ X / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


class ReferenceSample(NamedTuple):
    """The reference at time t. Position/velocity/acceleration inertial; Euler (zyx) angles and their
    rates; quaternion [x, y, z, w]; omega / omega_dot in the desired body frame; joints."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    euler: np.ndarray
    euler_rate: np.ndarray
    euler_acc: np.ndarray
    quaternion: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray

    @property
    def xi_e(self) -> np.ndarray:
        """xi_e,d = [eta1_d, eta2_d, q_d] (2.10): x1_d of the HOSMO surfaces."""
        return np.concatenate([self.position, self.euler, self.q])

    @property
    def xi_e_dot(self) -> np.ndarray:
        return np.concatenate([self.velocity, self.euler_rate, self.qdot])

    @property
    def xi_e_ddot(self) -> np.ndarray:
        return np.concatenate([self.acceleration, self.euler_acc, self.qddot])

    @property
    def zeta_d(self) -> np.ndarray:
        """[R_d^T v, omega_d, qdot_d]: the desired velocity (2.4) in the desired body frame."""
        from vehicle.so3 import unit_quat_to_matrix as quat_to_matrix

        return np.concatenate([quat_to_matrix(self.quaternion).T @ self.velocity, self.omega, self.qdot])


class Reference:
    """The filter state over a Schedule. `update(t)` advances it (exactly) to t and returns the sample."""

    def __init__(self, schedule: Schedule):
        if not isinstance(schedule, Schedule):
            raise ValueError(f"schedule: expected Schedule, got {type(schedule).__name__}")
        self.schedule = schedule
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        """Filter at rest on the set-point of time t0."""
        self.t = float(t0)
        self.state = np.zeros((self.schedule.n, 3))
        self.state[:, 0] = self.schedule.setpoint(self.t)
        self._seg_end = -math.inf  # the current set-point segment [.., _seg_end) and its value (cached)
        self._seg_r = None

    def _step(self, h: float, r: np.ndarray) -> None:
        key = round(h, 12)
        mats = self._cache.get(key)
        if mats is None:
            if len(self._cache) > 64:
                self._cache.clear()
            mats = self._cache[key] = filter_matrices(self.schedule.omega, self.schedule.damping, h)
        phi, gamma = mats
        self.state = (phi @ self.state[:, :, None])[:, :, 0] + gamma * r[:, None]

    def update(self, t: float) -> ReferenceSample:
        """Advance to time t >= the current time and return the reference sample there."""
        t = float(t)
        if not math.isfinite(t) or t < self.t - 1e-12:
            raise ValueError(f"t: must be finite and not before the filter time {self.t}, got {t}")
        sch = self.schedule
        while t - self.t > 1e-12:
            if self.t >= self._seg_end:  # entered a new set-point segment
                self._seg_end, self._seg_r = sch.next_change(self.t), sch.setpoint(self.t)
            end = min(t, self._seg_end)
            self._step(end - self.t, self._seg_r)
            self.t = end
        self.t = max(self.t, t)
        return self.sample()

    def sample(self) -> ReferenceSample:
        """The sample at the current filter time (patterns applied)."""
        s = self.state
        pos, vel, acc = s[:, 0].copy(), s[:, 1].copy(), s[:, 2].copy()
        sch = self.schedule
        if sch.pattern == "circle":
            o, do, ddo = sch.circle_offset(self.t)
            idx = [6 + j for j in sch.pattern_joints]
            pos[idx] += o
            vel[idx] += do
            acc[idx] += ddo
        eul, deul, ddeul = pos[3:6], vel[3:6], acc[3:6]
        e, de = eul.tolist(), deul.tolist()  # the SO(3) helpers run on Python floats
        E = euler_rate_inverse(e)
        omega = E @ deul
        omega_dot = E @ ddeul + euler_rate_inverse_dot(e, de) @ deul
        return ReferenceSample(
            self.t,
            pos[0:3],
            vel[0:3],
            acc[0:3],
            eul,
            deul,
            ddeul,
            quaternion_from_euler(e),
            omega,
            omega_dot,
            pos[6:],
            vel[6:],
            acc[6:],
        )


def sample_path(schedule: Schedule, times: np.ndarray) -> list[ReferenceSample]:
    """The reference at each of the increasing `times` (from a fresh filter reset at times[0])."""
    ref = Reference(schedule)
    ref.reset(float(times[0]))
    return [ref.update(float(t)) for t in times]
