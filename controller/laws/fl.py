"""Feedback linearisation on the nominal model (7.31).

    tau = M(x) (-k_p sigma + zeta_r_dot) + C zeta + D zeta + g,   sigma = zeta - zeta_r

with C zeta + D zeta + g = h(x, zeta) of the nominal model (the thesis prints D zeta_dot, a misprint: D acts
on zeta in (2.1)). On the nominal model this gives sigma_dot = -k_p sigma exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.laws.base import Law, LawOutput, gain_vector

Gain = float | tuple[float, ...]


@dataclass(frozen=True)
class FlParams:
    """Gain of (7.31), a scalar or one value per coordinate (n)."""

    kp: Gain = 10.0
    surface: str = "srmtp"
    surface_kp: Gain = 0.5
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1


class FeedbackLinearisation(Law):
    name = "fl"
    params_type = FlParams
    surfaces_allowed = ("srmtp", "virtual")
    needs_model = True

    def __init__(self, params: FlParams, n: int = 14, model=None):
        self.gain = gain_vector("kp", params.kp, n)
        super().__init__(params, n, model)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        x = self.state_x(err)
        a = -self.gain * sigma + self.zeta_r_dot(dt, err, zeta_r)
        tau = self.model.mass_matrix(x) @ a + self.model.bias(x, err.zeta)
        return LawOutput(tau, sigma)
