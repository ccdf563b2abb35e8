"""First-order sliding mode control (7.20) with a boundary-layer saturation (Remark 7.5).

    tau = g_hat(q, R) - K_d sigma - K sat(sigma / phi)

on sigma = zeta - zeta_r, (7.7) (SRMTP) or (6.43) (virtual reference). sat is the unit saturation, so inside
the layer |sigma_i| < phi_i the law is linear with slope K/phi (boundary = 0 gives the sgn of (7.20)).
g_hat is the nominal model's restoring-force vector (gravity_compensation, default on, needs `model`).
Theorem 7.2: with K >= kappa + K_0 (7.21)-(7.22), sigma reaches the layer in finite time and stays there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.laws.base import Law, LawOutput, gain_vector

Gain = float | tuple[float, ...]


@dataclass(frozen=True)
class SmcParams:
    """Gains of (7.20); each a scalar or one value per coordinate (n)."""

    K: Gain = 50.0
    Kd: Gain = 30.0
    boundary: Gain = 0.07  # boundary-layer width phi (Section 7.4.2: [0.07 e14])
    gravity_compensation: bool = True
    surface: str = "srmtp"
    surface_kp: Gain = 0.5
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1


class Smc(Law):
    name = "smc"
    params_type = SmcParams
    surfaces_allowed = ("srmtp", "virtual")

    def __init__(self, params: SmcParams, n: int = 14, model=None):
        self.K = gain_vector("K", params.K, n, allow_zero=True)
        self.Kd = gain_vector("Kd", params.Kd, n, allow_zero=True)
        self.boundary = gain_vector("boundary", params.boundary, n, allow_zero=True)
        self.needs_model = params.gravity_compensation
        super().__init__(params, n, model)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        b = self.boundary
        with np.errstate(divide="ignore", invalid="ignore"):
            sat = np.where(b > 0.0, np.clip(sigma / np.where(b > 0.0, b, 1.0), -1.0, 1.0), np.sign(sigma))
        tau = -self.Kd * sigma - self.K * sat
        if self.params.gravity_compensation:
            tau = tau + self.model.restoring(self.state_x(err))
        return LawOutput(tau, sigma)
