"""Fixed-step integrators on the configuration manifold ("Integration").

The state is (x, v): x the free-flyer configuration (position, unit quaternion, joint angles), v the velocity
in the body frame (2.3). `acc(t, x, v)` returns v̇; `integrate(x, dx)` is x ⊕ dx (pin.integrate: the base
pose on SE(3), so the quaternion stays unit without renormalising).

`rk4` is Runge-Kutta-Munthe-Kaas of order 4: the classical tableau applied to the increment θ of
x(t) = x₀ ⊕ θ(t), whose derivative is θ̇ = dexp⁻¹(θ, ξ) ≈ ξ + ½[θ, ξ] + ¹⁄₁₂[θ, [θ, ξ]] for the free-flyer's
SE(3) body twist ξ (joints are Euclidean: θ̇ = q̇). Summing the stages' body velocities without that
correction (the naive scheme) drops to second order: momentum drifted 1.1e-6 in 5 s at 1 ms, scaling as h²;
with it the error falls as h⁴ (tests/test_plant_integrator.py).

Every scheme takes `a0`, the acceleration at the start (t, x, v) when the caller already has it: the plant
evaluates its first stage itself (partly ahead of the command, `Plant.prepare`) and passes it in; with
a0=None the scheme calls acc(t, x, v). Either way the step is the same arithmetic on the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

Acc = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
Integrate = Callable[[np.ndarray, np.ndarray], np.ndarray]


def dexpinv_free_flyer(theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """dexp⁻¹ on the first 6 entries (SE(3) twist [v; ω], Pinocchio LOCAL) truncated after ad_θ², identity on
    the rest (joints): ξ + ½[θ, ξ] + ¹⁄₁₂[θ, [θ, ξ]], with [(ρ, φ), (v, ω)] = (φ × v + ρ × ω, φ × ω).
    On Python floats (six-vectors: cheaper than numpy calls)."""
    r0, r1, r2, p0, p1, p2 = theta[:6].tolist()
    v0, v1, v2, w0, w1, w2 = xi[:6].tolist()
    # c1 = [θ, ξ]
    a0 = p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1
    a1 = p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2
    a2 = p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0
    b0 = p1 * w2 - p2 * w1
    b1 = p2 * w0 - p0 * w2
    b2 = p0 * w1 - p1 * w0
    # c2 = [θ, c1]
    c0 = p1 * a2 - p2 * a1 + r1 * b2 - r2 * b1
    c1 = p2 * a0 - p0 * a2 + r2 * b0 - r0 * b2
    c2 = p0 * a1 - p1 * a0 + r0 * b1 - r1 * b0
    d0 = p1 * b2 - p2 * b1
    d1 = p2 * b0 - p0 * b2
    d2 = p0 * b1 - p1 * b0
    out = xi.copy()
    out[:6] = (
        v0 + (0.5 * a0 + c0 / 12.0),
        v1 + (0.5 * a1 + c1 / 12.0),
        v2 + (0.5 * a2 + c2 / 12.0),
        w0 + (0.5 * b0 + d0 / 12.0),
        w1 + (0.5 * b1 + d1 / 12.0),
        w2 + (0.5 * b2 + d2 / 12.0),
    )
    return out


def rk4(acc: Acc, integrate: Integrate, t: float, x: np.ndarray, v: np.ndarray, h: float, a0=None):
    """One RKMK4 step of (x⁻¹ẋ = v on the group, v̇ = acc) (module docstring): returns (x', v')."""
    a1 = acc(t, x, v) if a0 is None else a0
    v2 = v + 0.5 * h * a1
    th2 = 0.5 * h * v
    a2 = acc(t + 0.5 * h, integrate(x, th2), v2)
    k2 = dexpinv_free_flyer(th2, v2)
    v3 = v + 0.5 * h * a2
    th3 = 0.5 * h * k2
    a3 = acc(t + 0.5 * h, integrate(x, th3), v3)
    k3 = dexpinv_free_flyer(th3, v3)
    v4 = v + h * a3
    th4 = h * k3
    a4 = acc(t + h, integrate(x, th4), v4)
    k4 = dexpinv_free_flyer(th4, v4)
    x_new = integrate(x, (h / 6.0) * (v + 2.0 * (k2 + k3) + k4))
    return x_new, v + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)


def rk2(acc: Acc, integrate: Integrate, t: float, x: np.ndarray, v: np.ndarray, h: float, a0=None):
    """Heun's second-order step: returns (x', v')."""
    a1 = acc(t, x, v) if a0 is None else a0
    v2 = v + h * a1
    a2 = acc(t + h, integrate(x, h * v), v2)
    return integrate(x, 0.5 * h * (v + v2)), v + 0.5 * h * (a1 + a2)


def euler(acc: Acc, integrate: Integrate, t: float, x: np.ndarray, v: np.ndarray, h: float, a0=None):
    """Semi-implicit (symplectic) Euler: v' = v + h acc(x, v), x' = x ⊕ h v'. First order; for comparison."""
    v_new = v + h * (acc(t, x, v) if a0 is None else a0)
    return integrate(x, h * v_new), v_new


INTEGRATORS = {"rk4": rk4, "rk2": rk2, "euler": euler}
EVALUATIONS = {"rk4": 4, "rk2": 2, "euler": 1}


def substeps(dt: float, step: float) -> tuple[int, float]:
    """Cut a plant step dt into n equal integrator steps no longer than `step` (1e-9 relative slack)."""
    n = max(1, math.ceil(dt / step - 1e-9))
    return n, dt / n
