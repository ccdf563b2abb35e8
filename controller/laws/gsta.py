"""Generalized super-twisting algorithm, (4.1)-(4.2), with the input (4.11) or (4.37).

    u = -k1 phi1(sigma) + z,   z_dot = -k2 phi2(sigma)                                          (4.1)
    phi1 = |sigma|^(1/2) sgn(sigma) + beta sigma
    phi2 = 1/2 sgn(sigma) + 3/2 beta |sigma|^(1/2) sgn(sigma) + beta^2 sigma                    (4.2)

On the quaternion surface (4.6) tau = T(p_tilde)^-1 u (4.11) (input_transform, default on); on the HOSMO
surface (4.35) tau is (4.37); on the virtual (6.43) / SRMTP (7.7) surfaces tau = u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.laws.base import Law, LawOutput, gain_vector

Gain = float | tuple[float, ...]


def phi1(sigma: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """phi_1 of (4.2)/(6.8)."""
    return np.sqrt(np.abs(sigma)) * np.sign(sigma) + beta * sigma


def phi2(sigma: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """phi_2 of (4.2)/(6.8)."""
    s = np.sign(sigma)
    return 0.5 * s + 1.5 * beta * np.sqrt(np.abs(sigma)) * s + beta * beta * sigma


def phis(sigma: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(phi_1, phi_2) of (4.2) together, sharing |sigma|^(1/2) sgn(sigma) (one tick's worth of ufuncs)."""
    s = np.sign(sigma)
    r = np.sqrt(np.abs(sigma))
    rs = r * s
    bs = beta * sigma
    return rs + bs, 0.5 * s + 1.5 * beta * rs + beta * bs


@dataclass(frozen=True)
class GstaParams:
    """Gains of (4.1)-(4.2); each a scalar or one value per coordinate (n)."""

    k1: Gain = 1.0
    k2: Gain = 0.001
    beta: Gain = 1.0
    surface: str = "quaternion"
    surface_kp: Gain = 0.5
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1
    input_transform: bool = True


class Gsta(Law):
    name = "gsta"
    params_type = GstaParams

    def __init__(self, params: GstaParams, n: int = 14, model=None):
        self.k1 = gain_vector("k1", params.k1, n)
        self.k2 = gain_vector("k2", params.k2, n)
        self.beta = gain_vector("beta", params.beta, n, allow_zero=True)
        super().__init__(params, n, model)

    def _reset(self) -> None:
        self.z = np.zeros(self.n)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        p1, p2 = phis(sigma, self.beta)
        u = -self.k1 * p1 + self.z
        self.z -= dt * self.k2 * p2
        tau = self.sliding_input(err, u)
        return LawOutput(tau, sigma)
