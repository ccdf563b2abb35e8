"""Super-twisting algorithm with adaptive gains, (3.1)-(3.3) with the boundary alpha_m of (3.28).

    u = -alpha |sigma|^(1/2) sgn(sigma) + v,    v_dot = -beta sgn(sigma)                      (3.1)
    alpha_dot = omega1 sqrt(gamma1 / 2) if |sigma| > alpha_m, else 0                             (3.28)
    beta = 2 eps alpha + lambda + 4 eps^2                                                        (3.3)
    alpha <= alpha_max (ours, opt-in; None = unbounded, as printed; see gsta_adaptive's k1_max)

tau = u (3.7) on the quaternion (3.5), virtual (6.43) or SRMTP (7.7) surface (T(p_tilde)^-1 u when
input_transform is set, as (4.11) does for the GSTA); on the HOSMO surface (3.15), tau is (3.17).
LawOutput.k1 = alpha, k2 = beta.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.laws.base import Law, LawOutput, gain_vector, upper_bound

Gain = float | tuple[float, ...]


@dataclass(frozen=True)
class StaParams:
    """Gains of (3.1)-(3.3), (3.28); each a scalar or one value per coordinate (n)."""

    eps: Gain = 1e-5
    lam: Gain = 0.1
    gamma1: Gain = 1.0
    omega1: Gain = 1.0
    alpha_m: Gain = 0.05
    alpha0: Gain = 0.0  # initial alpha: the thesis prints none (our choice, docs/controllers.md)
    alpha_max: Gain | None = None  # upper bound on alpha (ours, opt-in): > 0, >= alpha0; None = unbounded
    surface: str = "virtual"
    surface_kp: Gain = 0.5  # K_p, K_q of (6.43) (the thesis prints none: our reconstruction)
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1
    input_transform: bool = False


class StaAdaptive(Law):
    name = "sta_adaptive"
    params_type = StaParams

    def __init__(self, params: StaParams, n: int = 14, model=None):
        p = params
        self.eps = gain_vector("eps", p.eps, n)
        self.lam = gain_vector("lam", p.lam, n)
        self.rate = gain_vector("omega1", p.omega1, n) * np.sqrt(gain_vector("gamma1", p.gamma1, n) / 2.0)
        self.alpha_m = gain_vector("alpha_m", p.alpha_m, n, allow_zero=True)
        self.alpha0 = gain_vector("alpha0", p.alpha0, n, allow_zero=True)
        self.alpha_max = (
            None if p.alpha_max is None else upper_bound("alpha_max", p.alpha_max, "alpha0", self.alpha0, n)
        )
        super().__init__(params, n, model)

    def _reset(self) -> None:
        self.alpha = self.alpha0.copy()
        self.v = np.zeros(self.n)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        s = np.sign(sigma)
        beta = 2.0 * self.eps * self.alpha + self.lam + 4.0 * self.eps**2
        u = -self.alpha * np.sqrt(np.abs(sigma)) * s + self.v
        k1, k2 = self.alpha.copy(), beta
        self.v -= dt * beta * s
        self.alpha += dt * self.rate * (np.abs(sigma) > self.alpha_m)
        if self.alpha_max is not None:
            np.minimum(self.alpha, self.alpha_max, out=self.alpha)
        tau = self.sliding_input(err, u)
        return LawOutput(tau, sigma, k1, k2)
