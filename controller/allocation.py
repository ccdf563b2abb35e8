"""Thruster allocation: generalized force tau (14) -> thruster forces and joint torques, thesis (2.2).

tau = [T(q) tau_thr ; tau_q] (2.2): the base wrench (first 6 entries, base body frame) is distributed onto
the m thrusters through the thruster configuration matrix T(q) (6 x m, vehicle.thrust_matrix); the joint
torques are passed through and limited to +-torque_limit.

Method: a damped least-squares inverse of T from its SVD (T^T (T T^T)^-1 from Cholesky factorisations of
T T^T when no singular value is below `sigma_eps`: the same result, cheaper), with the damping switched on
only for singular values below `sigma_eps` (the roll direction of the straight robot, whose thrusters all
act through the link axis, has a zero singular value: that part of the request is not distributed, which
is exactly what the thesis says the I-shape allocation should have done, Section 2.3.3). Thrust limits:
thrusters whose force exceeds their limit are fixed at the limit and the remaining wrench is re-solved
over the free thrusters (pseudo-inverse redistribution), at most `iterations` times, then clipped. The
achieved wrench T f and the error requested - achieved (Figure 4.4) are returned for logging.

Thruster-joint coupling: a thruster on link 3 or 7 pushes on the joints between it and the base link too:
the generalized force of the thrusts is B(q) f (vehicle.thruster_jacobian, 14 x m), of which (2.2) keeps
only T = B[:6]. When the joint rows B_q = B[6:] are given, the joint torques are commanded as tau_q - B_q f,
so that B f + [0; tau_q,cmd] = tau exactly (within the torque limit): the allocation then delivers the
generalized force the law asked for on the physical plant, as (2.2) assumes. Without it (B_q = None, the
thesis's (2.2) literally) the 0.1-0.3 Nm per newton of coupling on joints 3-6 drives the weakly-gained
joints of the Table 6.x presets away from their set-points (tests/test_controller_closed_loop.py).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from vehicle.so3 import is_finite


@dataclasses.dataclass(frozen=True)
class AllocationParams:
    """f_max: per-thruster limit [N]; torque_limit [Nm]; sigma_eps (N/N or Nm/N); lambda_max; saturation."""

    f_max: tuple[float, ...]
    torque_limit: float = 16.0
    sigma_eps: float = 0.05
    lambda_max: float = 0.05
    rank_tol: float = 1e-9
    saturation: str = "redistribute"  # "redistribute" | "clip" | "scale"
    iterations: int = 4

    def __post_init__(self):
        f = np.asarray(self.f_max, dtype=float)
        if f.ndim != 1 or f.size == 0 or not np.isfinite(f).all() or np.any(f <= 0):
            raise ValueError(f"AllocationParams.f_max must be positive numbers, got {self.f_max!r}")
        for name in ("torque_limit", "sigma_eps", "lambda_max", "rank_tol"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"AllocationParams.{name} must be finite and >= 0, got {v!r}")
        if self.saturation not in ("redistribute", "clip", "scale"):
            raise ValueError(
                f"AllocationParams.saturation must be redistribute|clip|scale, got {self.saturation!r}"
            )
        object.__setattr__(self, "f_max", tuple(float(x) for x in f))
        f.flags.writeable = False
        object.__setattr__(self, "_f_max", f)  # the array form, for allocate (not a field)

    @classmethod
    def from_description(cls, desc, **overrides) -> AllocationParams:
        """Limits from a vehicle.Description (per-thruster maximum thrust, joint torque limit)."""
        f_max = tuple(float(th.max_thrust_n) for th in desc.thrusters)
        kw = {"f_max": f_max, "torque_limit": float(desc.joint_torque_limit_nm)}
        kw.update(overrides)
        return cls(**kw)


class Allocation(NamedTuple):
    """Result of `allocate`: everything a tick logs."""

    thrust: np.ndarray  # (m,) N
    joint_torque: np.ndarray  # (n-1,) Nm, limited
    wrench: np.ndarray  # (6,) achieved T f
    wrench_error: np.ndarray  # (6,) requested - achieved (Figure 4.4)
    saturated: np.ndarray  # (m,) bool: thruster at its limit
    torque_limited: np.ndarray  # (n-1,) bool
    coupling: np.ndarray  # (n-1,) B_q f, the joint torque the thrusts make (zeros when B_q not given)


def damped_inverse(T: np.ndarray, params: AllocationParams) -> np.ndarray:
    """T^+ (m x 6) = V diag(s/(s^2 + l_i^2)) U^T, l_i^2 = (1 - (s_i/eps)^2) lambda_max^2 for s_i < eps.
    With m >= 6 and every s_i >= sigma_eps this is T^T (T T^T)^-1, taken in that closed form (as
    `_full_rank_solve`); otherwise from the SVD."""
    if T.shape[1] >= T.shape[0]:
        A = T @ T.T
        floor = max(params.sigma_eps, params.rank_tol) ** 2
        if floor > 0.0 and lapack.dpotrf(A - floor * np.eye(A.shape[0]))[1] == 0:
            _, Y, info = lapack.dposv(A, T)
            if info == 0:
                return Y.T
    U, s, Vt = np.linalg.svd(T, full_matrices=False)
    return (Vt.T * _inverse_gains(s, params)) @ U.T


def _inverse_gains(s: np.ndarray, params: AllocationParams) -> np.ndarray:
    """s / (s^2 + lambda^2) per singular value (1/s when every s >= sigma_eps, the common case)."""
    if s[-1] >= params.sigma_eps and s[-1] > params.rank_tol:
        return 1.0 / s
    lam2 = np.where(s < params.sigma_eps, (1.0 - (s / params.sigma_eps) ** 2) * params.lambda_max**2, 0.0)
    den = s * s + lam2
    return np.where((s > params.rank_tol) & (den > 0), s / np.where(den > 0, den, 1.0), 0.0)


_EYE6 = np.eye(6)


def _full_rank_solve(T: np.ndarray, w: np.ndarray, params: AllocationParams) -> np.ndarray | None:
    """T^+ w = T^T (T T^T)^-1 w when every singular value of T is >= sigma_eps (no damping: the C-shape's
    common case): a Cholesky factorisation of T T^T - sigma_eps^2 I decides (it exists exactly when the
    smallest singular value is above sigma_eps) and one Cholesky solve gives the result (two small LAPACK
    calls, cheaper than an eigen-decomposition or the SVD); None when damping applies (the SVD path then)."""
    A = T @ T.T
    floor = max(params.sigma_eps, params.rank_tol) ** 2
    if floor <= 0.0 or lapack.dpotrf(A - floor * _EYE6)[1] != 0:
        return None
    _, y, info = lapack.dposv(A, w)
    return T.T @ y if info == 0 else None


def allocate(
    tau: np.ndarray,
    T: np.ndarray,
    params: AllocationParams,
    Bq: np.ndarray | None = None,
    checked: bool = True,
):
    """Split tau (6 + n-1) into thruster forces through T (6 x m) and limited joint torques (2.2).

    Bq: the joint rows of B(q) (n-1 x m); when given, the thrusts' joint coupling is compensated (module doc).
    checked=False skips the input checks (the controller tick: tau checked finite by the law, T and Bq from
    the vehicle's kinematics).
    """
    f_max = params._f_max
    m = f_max.size
    if checked:
        tau, T, Bq = _checked_inputs(tau, T, Bq, m)
    w = tau[:6]
    f = _full_rank_solve(T, w, params)
    if f is None:
        U, s, Vt = np.linalg.svd(T, full_matrices=False)
        f = Vt.T @ (_inverse_gains(s, params) * (U.T @ w))
    absf = np.abs(f)
    if params.saturation == "redistribute" and np.greater(absf, f_max * (1 + 1e-12)).any():
        fixed = np.zeros(m, dtype=bool)
        for _ in range(params.iterations):
            over = (np.abs(f) > f_max * (1 + 1e-12)) & ~fixed
            if not over.any():
                break
            fixed |= over
            f[over] = np.sign(f[over]) * f_max[over]
            free = ~fixed
            if not free.any():
                break
            residual = w - T[:, fixed] @ f[fixed]
            f[free] = damped_inverse(T[:, free], params) @ residual
    elif params.saturation == "scale":
        r = np.max(absf / f_max)
        if r > 1.0:
            f = f / r
    f = np.minimum(np.maximum(f, -f_max), f_max)  # clip (np.clip's wrapper costs more on 12 values)
    tq_lim = params.torque_limit
    tq_des = tau[6:]
    coupling = np.zeros(tq_des.size)
    if Bq is not None:
        coupling = Bq @ f
        tq_des = tq_des - coupling
    tq = np.minimum(np.maximum(tq_des, -tq_lim), tq_lim)
    achieved = T @ f
    return Allocation(
        thrust=f,
        joint_torque=tq,
        wrench=achieved,
        wrench_error=w - achieved,
        saturated=np.abs(f) >= f_max * (1 - 1e-9),
        torque_limited=np.abs(tq_des) > tq_lim,
        coupling=coupling,
    )


def _checked_inputs(tau, T, Bq, m: int):
    tau = np.asarray(tau, dtype=float)
    T = np.asarray(T, dtype=float)
    if T.shape != (6, m):
        raise ValueError(f"allocate: T has shape {T.shape}, expected (6, {m})")
    if tau.ndim != 1 or tau.size < 6:
        raise ValueError(f"allocate: tau must be a vector of 6 + n-1 entries, got shape {tau.shape}")
    if not np.isfinite(tau).all():
        raise ValueError(f"allocate: tau is not finite: {tau}")
    if not is_finite(T):
        raise ValueError("allocate: T is not finite")
    if Bq is not None:
        Bq = np.asarray(Bq, dtype=float)
        if Bq.shape != (tau.size - 6, m):
            raise ValueError(f"allocate: Bq has shape {Bq.shape}, expected ({tau.size - 6}, {m})")
    return tau, T, Bq


def thrust_to_command(thrust: np.ndarray, f_max: np.ndarray) -> np.ndarray:
    """The driver's linear map of Section 2.4.2: command = 100 f / f_max, clipped to [-100, 100]."""
    return np.clip(100.0 * np.asarray(thrust) / np.asarray(f_max), -100.0, 100.0)
