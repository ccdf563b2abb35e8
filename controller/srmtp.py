"""Singularity-robust multiple task-priority (SRMTP) inverse kinematics, thesis Section 7.2.

A regulation task i has a task error chi_tilde_i = chi_{i,d} - chi_i (7.4) and a task Jacobian J_i with
chi_dot_i = J_i zeta (7.3). The reference velocity is (7.6)

    zeta_r = J_1^+ (chi_dot_1d + L_1 e_1) + N_1 J_2^+ (chi_dot_2d + L_2 e_2) + ... + N_{1..k-1} J_k^+ (...)

Here each task carries a priority `level`; a task is projected onto the null space of every task on a
higher-priority (smaller) level. With levels (1, 2, 3) this is (7.6); with levels (1, 2, 2) it is (7.29),
where tasks 2 and 3 are both projected by N_1 only (they are compatible by construction).

Choices (documented because the thesis leaves them open):

- J^+ is the damped pseudo-inverse of Nakamura/Chiaverini: from the SVD J = U S V^T,
  J^+ = V diag(s / (s^2 + lambda^2)) U^T with lambda^2 = (1 - (s_min/eps)^2) lambda_max^2 when the smallest
  singular value s_min < eps, else 0 (the exact right pseudo-inverse J^T (J J^T)^-1 of (7.5) away from
  singularities, bounded near them).
- Away from singularities (s_min >= max(eps, 1e-3)) the same J^+ and N are computed in closed form from a
  Cholesky factorisation of J J^T (cheaper than the SVD; `_pinv_rowspace`), near them from the SVD.
- N = I - V_r V_r^T from the same SVD (V_r: right singular vectors with s > rank_tol): an exact orthogonal
  projector, so J N = 0 up to the dropped singular values, even where J^+ is damped.
- Orientation task errors are rotation vectors in the task frame, Log(R^T R_d), so that with the body
  Jacobian (LOCAL) of that frame chi_tilde_dot = -J zeta to first order (7.11). Pitch/yaw tasks use the
  zyx Euler angles and the exact map from body angular velocity to [theta_dot, psi_dot]; at roll = pitch =
  0 its Jacobian is rows 5-6 of the frame's body Jacobian, as in (7.29).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.linalg import lapack

from vehicle.so3 import euler_rate_matrix, euler_zyx, is_finite, log3


@dataclasses.dataclass(frozen=True)
class SrmtpParams:
    """Pseudo-inverse damping: eps is the singular value where damping starts, lambda_max its maximum."""

    eps: float = 0.05
    lambda_max: float = 0.05
    rank_tol: float = 1e-6

    def __post_init__(self):
        for name in ("eps", "lambda_max", "rank_tol"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"SrmtpParams.{name} must be finite and >= 0, got {v!r}")


@dataclasses.dataclass(frozen=True)
class Task:
    """A regulation task: error chi_tilde = chi_d - chi (7.4), Jacobian (m, nv), gain Lambda (diag/full)."""

    error: np.ndarray
    jacobian: np.ndarray
    gain: np.ndarray
    level: int = 1
    chi_d_dot: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        e = np.asarray(self.error, dtype=float)
        J = np.asarray(self.jacobian, dtype=float)
        L = np.asarray(self.gain, dtype=float)
        label = f"task {self.name!r}" if self.name else "task"
        if e.ndim != 1 or J.ndim != 2 or J.shape[0] != e.shape[0]:
            raise ValueError(f"{label}: error {e.shape} and jacobian {J.shape} do not match")
        if L.ndim == 0:
            L = np.full(e.shape[0], float(L))
        if L.shape not in ((e.shape[0],), (e.shape[0], e.shape[0])):
            raise ValueError(f"{label}: gain shape {L.shape} does not match task dimension {e.shape[0]}")
        for what, a in (("error", e), ("jacobian", J), ("gain", L)):
            if not is_finite(a):
                raise ValueError(f"{label}: {what} is not finite")
        object.__setattr__(self, "error", e)
        object.__setattr__(self, "jacobian", J)
        object.__setattr__(self, "gain", L)
        if self.chi_d_dot is not None:
            c = np.asarray(self.chi_d_dot, dtype=float)
            if c.shape != e.shape or not is_finite(c):
                raise ValueError(f"{label}: chi_d_dot must be finite with shape {e.shape}")
            object.__setattr__(self, "chi_d_dot", c)

    @classmethod
    def unchecked(cls, error, jacobian, gain, level=1, name="") -> Task:
        """A Task without the checks of __post_init__, for a caller whose error (m,), jacobian (m, nv) and
        gain (m,) are float arrays, finite and of matching shapes by construction (the controller tick:
        the estimator's state, the vehicle's Jacobians, the configured gains)."""
        t = object.__new__(cls)
        for k, v in (("error", error), ("jacobian", jacobian), ("gain", gain), ("level", level),
                     ("chi_d_dot", None), ("name", name)):  # fmt: skip
            object.__setattr__(t, k, v)
        return t

    def command(self) -> np.ndarray:
        """chi_dot_d + Lambda chi_tilde, the task-space velocity of (7.5)."""
        u = self.gain * self.error if self.gain.ndim == 1 else self.gain @ self.error
        return u if self.chi_d_dot is None else u + self.chi_d_dot


def damped_pinv(J: np.ndarray, params: SrmtpParams = SrmtpParams()) -> np.ndarray:
    """Damped right pseudo-inverse (see module docstring); equals J^T (J J^T)^-1 when s_min >= eps."""
    return _damped_pinv_svd(np.linalg.svd(J, full_matrices=False), params)


def _damped_pinv_svd(svd, params: SrmtpParams) -> np.ndarray:
    U, s, Vt = svd
    smin = s[-1] if s.size else 0.0
    lam2 = 0.0
    if params.eps > 0.0 and smin < params.eps:
        lam2 = (1.0 - (smin / params.eps) ** 2) * params.lambda_max**2
    if lam2 > 0.0:
        inv = s / (s * s + lam2)
    else:
        inv = np.where(s > params.rank_tol, 1.0 / np.where(s > 0, s, 1.0), 0.0)
    return (Vt.T * inv) @ U.T


def null_projector(J: np.ndarray, params: SrmtpParams = SrmtpParams()) -> np.ndarray:
    """N = I - V_r V_r^T, the orthogonal projector onto the null space of J (N_i of (7.6))."""
    return _projector_svd(np.linalg.svd(J, full_matrices=False), J.shape[1], params)


def _projector_svd(svd, nv: int, params: SrmtpParams) -> np.ndarray:
    _, s, Vt = svd
    Vr = Vt[s > params.rank_tol]
    return np.eye(nv) - Vr.T @ Vr


def srmtp(tasks: Sequence[Task], params: SrmtpParams = SrmtpParams()) -> np.ndarray:
    """Reference velocity zeta_r of (7.6) / (7.29) / (2.13) for `tasks` (ordered by their `level`)."""
    if not tasks:
        raise ValueError("srmtp: no tasks")
    nv = tasks[0].jacobian.shape[1]
    for t in tasks:
        if t.jacobian.shape[1] != nv:
            raise ValueError(f"srmtp: task {t.name!r} has {t.jacobian.shape[1]} columns, expected {nv}")
    levels = sorted({t.level for t in tasks})
    zeta_r = np.zeros(nv)
    project = None  # v -> N v for the tasks of the current level (None: identity)
    for k, level in enumerate(levels):
        here = [t for t in tasks if t.level == level]
        for t in here:
            pinv, rowspace = _pinv_rowspace(t.jacobian, params)
            term = pinv @ t.command()
            zeta_r += term if project is None else project(term)
        if k + 1 < len(levels):
            above = [t for t in tasks if t.level <= level]
            if len(above) == 1:  # N_1 from the decomposition already made for J_1^+
                project = _projector(rowspace)
            else:
                N = null_projector(np.vstack([t.jacobian for t in above]), params)
                project = N.__matmul__
    return zeta_r


def _projector(rowspace):
    """v -> (I - V_r V_r^T) v; rowspace is the matrix V_r V_r^T or the pair (J^+, J) with V_r V_r^T = J^+ J
    (the closed form of `_pinv_rowspace`, applied as two matrix-vector products)."""
    if isinstance(rowspace, tuple):
        pinv, J = rowspace
        return lambda v: v - pinv @ (J @ v)
    return lambda v: v - rowspace @ v


_EYES = {k: np.eye(k) for k in range(1, 13)}


def _eye(m: int) -> np.ndarray:
    e = _EYES.get(m)
    return np.eye(m) if e is None else e


def _pinv_rowspace(J: np.ndarray, params: SrmtpParams):
    """(J^+, V_r V_r^T) of damped_pinv / null_projector (N = I - V_r V_r^T); V_r V_r^T as the pair (J^+, J)
    in the closed-form case (see _projector).

    A wide J whose smallest singular value is at least max(eps, 1e-3) (no damping, full row rank: the
    common case, e.g. the end-pose Jacobians of (2.13), which the free base keeps at full rank) takes the
    exact closed forms J^+ = J^T (J J^T)^-1 and V_r V_r^T = J^+ J: a Cholesky factorisation of
    J J^T - max(eps, 1e-3)^2 I decides (it exists exactly when every singular value is above that floor) and
    one Cholesky solve gives J^+ (two small LAPACK calls, cheaper than an eigen-decomposition and far cheaper
    than the SVD); anything else takes the SVD path."""
    m, n = J.shape
    if m <= n:
        A = J @ J.T
        floor = max(params.eps, 1e-3) ** 2
        # smallest eigenvalue s_min^2 of A above the floor <=> A - floor I is positive definite (Cholesky)
        if lapack.dpotrf(A - floor * _eye(m))[1] == 0:
            _, Y, info = lapack.dposv(A, J)  # (J J^T)^-1 J = (J^+)^T
            if info == 0:
                pinv = Y.T
                return pinv, (pinv, J)
    svd = np.linalg.svd(J, full_matrices=False)
    _, s, Vt = svd
    Vr = Vt[s > params.rank_tol]
    return _damped_pinv_svd(svd, params), Vr.T @ Vr


# --- task errors and Jacobians ---------------------------------------------------------------------------


def pose_error(position, rotation, position_d, rotation_d) -> np.ndarray:
    """chi_tilde of a pose task in the frame's own axes: [R^T (p_d - p); Log(R^T R_d)] (6,)."""
    R = np.asarray(rotation)
    return np.concatenate([R.T @ (np.asarray(position_d) - np.asarray(position)), log3(R.T @ rotation_d)])


def pose_task(
    position, rotation, jacobian, position_d, rotation_d, gain, level=1, name="pose", checked: bool = True
) -> Task:
    """Pose of a frame (centre link: J = [I6 0]; front end J_cf; back end J_cb), as in (2.13).
    checked=False builds it with Task.unchecked (see there)."""
    err = pose_error(position, rotation, position_d, rotation_d)
    if not checked:
        return Task.unchecked(err, jacobian, gain, level, name)
    return Task(err, jacobian, gain, level, name=name)


def pitch_yaw_task(rotation, jacobian, pitch_d, yaw_d, gain, level=2, name="pitch_yaw") -> Task:
    """Pitch and yaw of a frame (tasks 2 and 3 of (7.29)): chi = [theta, psi], J = rows 2-3 of T(Theta) J_w.

    `jacobian` is the frame's (6, nv) body Jacobian; its angular rows are mapped by the Euler-rate matrix,
    which at phi = theta = 0 selects rows 5-6 of the body Jacobian exactly as the thesis writes.
    """
    eul = euler_zyx(np.asarray(rotation))
    if abs(np.cos(eul[1])) < 1e-3:
        raise ValueError(f"{name}: pitch {eul[1]:.4f} rad is at the Euler singularity")
    err = np.array([pitch_d - eul[1], _wrap(yaw_d - eul[2])])
    J = euler_rate_matrix(eul)[1:3] @ np.asarray(jacobian)[3:6]
    return Task(err, J, gain, level, name=name)


def centre_jacobian(nv: int = 14) -> np.ndarray:
    """Task 1 Jacobian of Section 7.4.1 for the centre link as base: [I_6 0]."""
    J = np.zeros((6, nv))
    J[:, :6] = np.eye(6)
    return J


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


class ReferenceRate:
    """zeta_r_dot by a first-order filtered backward difference, for the laws that use it (7.20), (7.30)."""

    def __init__(self, nv: int = 14, tau_s: float = 0.05):
        if not (np.isfinite(tau_s) and tau_s >= 0):
            raise ValueError(f"ReferenceRate.tau_s must be finite and >= 0, got {tau_s!r}")
        self.tau_s = tau_s
        self.nv = nv
        self.reset()

    def reset(self):
        self._prev = None
        self.value = np.zeros(self.nv)

    def update(self, zeta_r: np.ndarray, dt: float) -> np.ndarray:
        if dt <= 0:
            raise ValueError(f"ReferenceRate.update: dt must be > 0, got {dt!r}")
        if self._prev is not None:
            raw = (zeta_r - self._prev) / dt
            a = dt / (self.tau_s + dt)
            self.value = self.value + a * (raw - self.value)
        self._prev = np.array(zeta_r, dtype=float)
        return self.value
