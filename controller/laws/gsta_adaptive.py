"""Generalized super-twisting algorithm with adaptive gains, (6.7)-(6.9) with the boundary of (6.51).

    u = -k1 phi1(sigma) + z,   z_dot = -k2 phi2(sigma)                                          (6.7), (6.8)
    k1_dot = omega1 sqrt(gamma1 / 2) if |sigma| > alpha_m, else 0                                (6.51a)
    k2 = 2 eps k1 + lambda + 4 eps^2                                                             (6.51b)
    k1 <= k1_max (ours, opt-in; None = unbounded, as printed)

k1_max: (6.51a) as printed only ever increases k1 (the boundary alpha_m is there because otherwise the
gains "increase to infinity", Section 6.2.2). Where |sigma| cannot be held inside alpha_m (the lab profile's
thruster lag and dead zone, docs/controllers.md item 8) k1 still grows without end and the thrusters
saturate; the bound clips k1 after each step of (6.51a), and k2 follows through (6.51b). None, the default,
leaves every preset exactly as printed (bit for bit).

eps is given directly (Tables 6.1, 7.2, 7.8) or, when `eps` is None, set as Theorem 6.1 requires from
omega2 and gamma2: eps = omega2 / (2 omega1) sqrt(gamma2 / gamma1) (Section 6.2.2).
tau = u (6.44) on the virtual (6.43) / SRMTP (7.7) surfaces; T^-1 u (4.11) on the quaternion surface; (4.37)
with u = u_AGSTA on the HOSMO surface. LawOutput.k1, k2 are the adaptive gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.laws.base import Law, LawOutput, gain_vector, upper_bound
from controller.laws.gsta import phis

Gain = float | tuple[float, ...]


@dataclass(frozen=True)
class GstaAdaptiveParams:
    """Gains of (6.7)-(6.9), (6.51); each a scalar or one value per coordinate (n)."""

    eps: Gain | None = 1e-5
    lam: Gain = 0.1
    gamma1: Gain = 1.0
    omega1: Gain = 1.0
    beta: Gain = 5.0
    alpha_m: Gain = 0.05
    omega2: Gain | None = None  # with gamma2, sets eps (Theorem 6.1) when eps is None
    gamma2: Gain | None = None
    k1_0: Gain = 0.0  # initial k1: the thesis prints none (our choice, docs/controllers.md)
    k1_max: Gain | None = None  # upper bound on k1 (ours, opt-in): > 0, >= k1_0; None = unbounded (6.51a)
    surface: str = "virtual"
    surface_kp: Gain = 0.5
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1
    input_transform: bool = True


def theorem_6_1_eps(omega1, gamma1, omega2, gamma2) -> np.ndarray:
    """eps = omega2 / (2 omega1) sqrt(gamma2 / gamma1) (Theorem 6.1, (6.42))."""
    return np.asarray(omega2) / (2.0 * np.asarray(omega1)) * np.sqrt(np.asarray(gamma2) / np.asarray(gamma1))


class GstaAdaptive(Law):
    name = "gsta_adaptive"
    params_type = GstaAdaptiveParams

    def __init__(self, params: GstaAdaptiveParams, n: int = 14, model=None):
        p = params
        omega1 = gain_vector("omega1", p.omega1, n)
        gamma1 = gain_vector("gamma1", p.gamma1, n)
        if p.eps is None:
            if p.omega2 is None or p.gamma2 is None:
                raise ValueError("eps: give eps, or omega2 and gamma2 (Theorem 6.1)")
            self.eps = gain_vector(
                "eps",
                theorem_6_1_eps(
                    omega1, gamma1, gain_vector("omega2", p.omega2, n), gain_vector("gamma2", p.gamma2, n)
                ),
                n,
            )
        else:
            self.eps = gain_vector("eps", p.eps, n)
        self.lam = gain_vector("lam", p.lam, n)
        self.rate = omega1 * np.sqrt(gamma1 / 2.0)
        self.beta = gain_vector("beta", p.beta, n)
        self.alpha_m = gain_vector("alpha_m", p.alpha_m, n, allow_zero=True)
        self.k1_0 = gain_vector("k1_0", p.k1_0, n, allow_zero=True)
        self.k1_max = None if p.k1_max is None else upper_bound("k1_max", p.k1_max, "k1_0", self.k1_0, n)
        self._k2_0 = self.lam + 4.0 * self.eps**2  # the constant part of (6.51b)
        super().__init__(params, n, model)

    def _reset(self) -> None:
        self.k1 = self.k1_0.copy()
        self.z = np.zeros(self.n)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        k2 = 2.0 * self.eps * self.k1 + self._k2_0
        p1, p2 = phis(sigma, self.beta)
        u = -self.k1 * p1 + self.z
        k1 = self.k1.copy()
        self.z -= dt * k2 * p2
        self.k1 += dt * self.rate * (np.abs(sigma) > self.alpha_m)
        if self.k1_max is not None:
            np.minimum(self.k1, self.k1_max, out=self.k1)
        tau = self.sliding_input(err, u)
        return LawOutput(tau, sigma, k1, k2)
