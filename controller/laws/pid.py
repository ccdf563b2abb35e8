"""PID control laws: (5.1)/(5.4) on the tracking error, or (7.30) on the reference velocity.

surface "none" (5.1):  tau = -k_p xi_tilde_e - k_d (zeta - zeta_d) - k_i int xi_tilde_e dt
    xi_tilde_e is the Euler-angle error (2.12), as (5.1) and (5.4) define it and as Chapters 5 and 6 (Table
    6.4) use it: the orientation block is eta2 - eta2_d (zyx, each wrapped to [-pi, pi)), computed here from
    err.x and err.quaternion_d, not the quaternion error eps_tilde of (2.9) (about half the angle) that the
    sliding-mode surfaces use. A TrackingError without x or quaternion_d is taken as given (its xi_tilde is
    the error to act on). With the HOSMO (5.4), pass zeta = J_e^-1 x2_hat in err (controller.core does).
    body_frame_position (default on) expresses the position error in the base frame, R^T (eta1 - eta1_d),
    so that the base force points the right way at any heading; off gives (5.1) literally.
surface "srmtp" / "virtual" (7.30):  tau = -k_p sigma + k_d zeta_r_dot - k_i int sigma dt,
    sigma = zeta - zeta_r
The integrals are explicit Euler sums over the ticks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.laws.base import Law, LawOutput, gain_vector
from controller.surfaces import euler_error

Gain = float | tuple[float, ...]


@dataclass(frozen=True)
class PidParams:
    """Gains of (5.1)/(7.30); each a scalar or one value per coordinate (n)."""

    kp: Gain = 20.0
    kd: Gain = 0.4
    ki: Gain = 0.1
    surface: str = "none"
    surface_kp: Gain = 0.5
    surface_kq: Gain = 0.5
    surface_ko: Gain = 1.0  # K_o in sgn(eta_tilde) K_o of (6.43); the thesis has 1
    body_frame_position: bool = True


class Pid(Law):
    name = "pid"
    params_type = PidParams
    surfaces_allowed = ("none", "srmtp", "virtual")

    def __init__(self, params: PidParams, n: int = 14, model=None):
        self.gain_p = gain_vector("kp", params.kp, n, allow_zero=True)
        self.gain_d = gain_vector("kd", params.kd, n, allow_zero=True)
        self.gain_i = gain_vector("ki", params.ki, n, allow_zero=True)
        super().__init__(params, n, model)

    def _reset(self) -> None:
        self.integral = np.zeros(self.n)

    def _update(self, dt, err, sigma, zeta_r) -> LawOutput:
        if self.surface == "none":
            e = err.xi_tilde.copy()
            if err.x is not None and err.quaternion_d is not None:  # (2.12): eta2 - eta2_d
                e[3:6] = euler_error(err.x[3:7], err.quaternion_d)
            if self.params.body_frame_position and err.rotation is not None:
                e[0:3] = err.rotation.T @ e[0:3]
            zt = err.zeta if err.zeta_d is None else err.zeta - err.zeta_d
            tau = -self.gain_p * e - self.gain_d * zt - self.gain_i * self.integral
            self.integral += dt * e
            return LawOutput(tau, e)
        zr_dot = self.zeta_r_dot(dt, err, zeta_r)
        tau = -self.gain_p * sigma + self.gain_d * zr_dot - self.gain_i * self.integral
        self.integral += dt * sigma
        return LawOutput(tau, sigma)
