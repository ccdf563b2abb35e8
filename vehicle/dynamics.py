"""Dynamics terms of (2.1), M(q)ζ̇ + C(q,ζ)ζ + D(q,ζ)ζ + g(q,R) = τ, built link by link.

With J_i the body Jacobian of link i's centre, I_i = M_RB,i + M_A,i its rigid-plus-added spatial inertia (link
frame, centre), ν_i = J_i ζ and a_i = J̇_i ζ:

    M(q)      = Σ J_iᵀ I_i J_i                                 (added mass inside M, never a lagged force)
    h(q, ζ)   = Σ J_iᵀ (I_i a_i + ν_i ×* I_i ν_i − w_drag,i − w_restoring,i)
    ν ×* I ν  = [ω × h₁; v × h₁ + ω × h₂],  [h₁; h₂] = I ν      (Kirchhoff / Fossen's C(ν)ν)

so h = C(ζ)ζ + D(ζ)ζ + g and M ζ̇ + h = τ. For the rigid part this is exactly Pinocchio's crba and
nonLinearEffects (tests check it); doing it in one batched pass is what makes the plant fast.
The kinetic energy ½ζᵀMζ is conserved by the unforced equations because ν ×* is skew.
Drag acts on the velocity relative to the water current (inertial frame, `current`), see `vehicle.hydro`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dposv

from .hydro import drag_wrenches
from .kinematics import update
from .model import NV, Data, Model, check_state, v_from_pin, v_to_pin, x_to_pin

ZERO3 = np.zeros(3)


def _current(current) -> np.ndarray | None:
    if current is None:
        return None
    c = np.asarray(current, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"current: expected a finite 3-vector [m/s], got {current!r}")
    return c if np.any(c) else None


# ad*_ν = [[S(ω), 0], [S(v), S(ω)]] is linear in ν: (ν @ _ADSTAR).reshape(6, 6), one matmul for all links
_ADSTAR = np.zeros((6, 36))
for _r, _c, _off in ((0, 0, 3), (3, 3, 3), (3, 0, 0)):  # block (row, col) and which part of ν (ω: 3, v: 0)
    for _k, (_i, _j, _sgn) in enumerate(
        [(0, 1, -1), (0, 2, 1), (1, 2, -1), (1, 0, 1), (2, 0, -1), (2, 1, 1)]
    ):
        _ADSTAR[_off + (2, 1, 0, 2, 1, 0)[_k], 6 * (_r + _i) + _c + _j] = _sgn


def link_wrenches(model: Model, data: Data, a: np.ndarray, current: np.ndarray | None) -> np.ndarray:
    """(9, 6) per-link body wrench whose Jacobian-transpose sum is h (module docstring); needs `update` with
    velocities first (data.nu, a)."""
    nu, inertia = data.nu, model.inertia
    f = inertia @ a[:, :, None]
    f += (nu @ _ADSTAR).reshape(-1, 6, 6) @ (inertia @ nu[:, :, None])
    f = f[:, :, 0]
    hydro = model.hydro
    if hydro.drag:
        if current is None:
            nu_r = nu
        else:
            nu_r = nu.copy()
            nu_r[:, :3] -= current @ data.R  # Rᵢᵀ v_c for every link
        f -= drag_wrenches(nu_r, model.drag)
    if model.restoring_active:
        # world up in each link frame, ez = Rᵀ e_z: force (B − W) ez, moment cg × (−W ez)
        f -= (model.restoring_map @ data.R[:, 2, :, None])[:, :, 0]
    return f


def terms_pin(model: Model, data: Data, xp, vp, current=None, mass: bool = True, thrust=None):
    """(M, h) in Pinocchio order in one kinematic pass; M is None when mass=False. Fills data (kinematics).
    With `thrust` (m,) [N], h also carries minus the thrusters' generalized force: h − B(q) thrust."""
    a = update(model, data, xp, vp, poses=model.restoring_active or current is not None)
    f = link_wrenches(model, data, a, current).reshape(-1)
    if thrust is not None:
        f -= model.thrust_map @ thrust
    Jf = data.J.reshape(-1, NV)
    JfT = Jf.T
    h = JfT @ f
    if not mass:
        return None, h
    return JfT @ (model.inertia @ data.J).reshape(-1, NV), h


def solve_spd(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve M x = b for symmetric positive definite M (Cholesky, LAPACK dposv)."""
    _, x, info = dposv(M, b)
    if info != 0:
        raise ValueError(f"mass matrix: not positive definite (LAPACK info {info})")
    return x


def _thesis(model: Model, M: np.ndarray | None, h: np.ndarray):
    if model.identity_order:
        return M, h
    iv = model.v_inv
    return (None if M is None else M[np.ix_(iv, iv)]), h[iv]


def mass_matrix(model: Model, data: Data, x) -> np.ndarray:
    """M(q) (14 × 14), rigid body plus added mass, thesis order (2.1)."""
    x, _ = check_state(x)
    update(model, data, x_to_pin(model, x))
    M = data.J.reshape(-1, NV).T @ (model.inertia @ data.J).reshape(-1, NV)
    return _thesis(model, M, np.zeros(NV))[0]


def bias(model: Model, data: Data, x, zeta, current=(0.0, 0.0, 0.0)) -> np.ndarray:
    """h = C(q,ζ)ζ + D(q,ζ)ζ + g(q,R) (14), thesis order, so that M ζ̇ + h = τ (2.1)."""
    x, zeta = check_state(x, zeta)
    _, h = terms_pin(model, data, x_to_pin(model, x), v_to_pin(model, zeta), _current(current), mass=False)
    return _thesis(model, None, h)[1]


def dynamics_terms(model: Model, data: Data, x, zeta, current=(0.0, 0.0, 0.0)):
    """(M, h) in one pass, thesis order (what a model-based controller needs per tick)."""
    x, zeta = check_state(x, zeta)
    M, h = terms_pin(model, data, x_to_pin(model, x), v_to_pin(model, zeta), _current(current))
    return _thesis(model, M, h)


def forward_dynamics(model: Model, data: Data, x, zeta, tau, current=(0.0, 0.0, 0.0)) -> np.ndarray:
    """ζ̇ = M⁻¹ (τ − h) (2.1); τ (14) is the generalized force [base wrench (body frame); joint torques]."""
    x, zeta = check_state(x, zeta)
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (NV,) or not np.all(np.isfinite(tau)):
        raise ValueError(f"tau: expected a finite vector of shape ({NV},), got shape {tau.shape}")
    M, h = terms_pin(model, data, x_to_pin(model, x), v_to_pin(model, zeta), _current(current))
    return v_from_pin(model, solve_spd(M, v_to_pin(model, tau) - h))


def kinetic_energy(model: Model, data: Data, x, zeta) -> float:
    """½ ζᵀ M(q) ζ (rigid plus added mass) [J]."""
    M = mass_matrix(model, data, x)
    zeta = np.asarray(zeta, dtype=float)
    return 0.5 * float(zeta @ M @ zeta)
