"""Higher-order sliding mode observer (HOSMO), thesis (3.10)-(3.11) / (4.30)-(4.31) / (5.2)-(5.3).

State x1 = xi_e = [eta1, eta2 (Euler zyx), q], x2 = J_e(eta2) zeta = d/dt xi_e, x3 = the unknown part F of
d/dt x2 (3.12). Per coordinate, with e1 = y - x1_hat (y the measured xi_e) and b = J_e M^-1 tau the known
input acceleration:

    z1 = k1 |e1|^(2/3) sgn(e1)                 x1_hat_dot = x2_hat + z1
    z2 = k2 |z1|^(1/2) sgn(z1)                 x2_hat_dot = x3_hat + z2 + b
    z3 = k3 sgn(z1)                            x3_hat_dot = z3

This is Levant's *recursive* second-order robust exact differentiator (Levant 2003, each stage
differentiates the previous stage's output: z2 = k2 |v0 - x2_hat|^(1/2) sgn(.), v0 = x1_hat_dot), and it is
the form in which the gains k1 = 6 L^(1/3), k2 = 11 L^(1/2), k3 = 6 L are dimensionally right (L a bound
on |d/dt F|, units of a third derivative). Written with e1 alone it is the thesis's (3.11),
z2 = k2' |e1|^(1/3) sgn(e1), with k2' = k2 sqrt(k1) = 11 sqrt(6) L^(2/3): the L^(2/3) scaling that
the non-recursive form needs. (Using 11 L^(1/2) directly as k2' in (3.11) would not scale with L.)

Integration: explicit Euler over dt (measured: the derivative error grows about linearly with dt; substeps
with the measurement held do not help; see tests/test_controller_hosmo.py). The orientation entries
of e1 are wrapped to (-pi, pi] so a yaw passing +-180 deg does not kick the observer.
Use `correct(y)` -> terms for the law, then `predict(dt, b)` with b from that tick's tau (the exact
explicit-Euler order), or `update(dt, y, b)` for both with a given b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.laws.base import HosmoTerms, check_dt, check_vector, gain_vector

Gain = float | tuple[float, ...]


def gains(L) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k1, k2, k3) = (6 L^(1/3), 11 L^(1/2), 6 L) of Section 3.2.2 ([19]) for the recursive form."""
    L = np.asarray(L, dtype=float)
    return 6.0 * np.cbrt(L), 11.0 * np.sqrt(L), 6.0 * L


@dataclass(frozen=True)
class HosmoParams:
    """L of (3.11) (a scalar or one value per coordinate); whether to wrap the orientation slots of e1."""

    L: Gain = 0.1
    wrap_orientation: bool = True


class HosmoState(NamedTuple):
    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x3_hat: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    z3: np.ndarray


class Hosmo:
    """The observer (3.10)-(3.11) over n coordinates; vectorised, one state per coordinate."""

    def __init__(self, params: HosmoParams = HosmoParams(), n: int = 14):
        self.params, self.n = params, n
        self.L = gain_vector("hosmo.L", params.L, n)
        self.k1, self.k2, self.k3 = gains(self.L)
        self._wrap = params.wrap_orientation and n >= 6
        self.reset(np.zeros(n))

    def reset(self, x1: np.ndarray, x2: np.ndarray | None = None, x3: np.ndarray | None = None) -> None:
        """Start from x1_hat = x1 (e.g. the first measurement), x2_hat, x3_hat (zeros by default)."""
        n = self.n
        self.x1 = check_vector("x1", x1, n).copy()
        self.x2 = np.zeros(n) if x2 is None else check_vector("x2", x2, n).copy()
        self.x3 = np.zeros(n) if x3 is None else check_vector("x3", x3, n).copy()
        self._y = self.x1.copy()
        self._z = (np.zeros(n), np.zeros(n), np.zeros(n))

    def _corrections(self, y: np.ndarray):
        e = y - self.x1
        if self._wrap:
            e[3:6] = (e[3:6] + math.pi) % (2.0 * math.pi) - math.pi
        s = np.sign(e)
        z1 = self.k1 * np.abs(e) ** (2.0 / 3.0) * s
        z2 = self.k2 * np.sqrt(np.abs(z1)) * s
        return z1, z2, self.k3 * s

    def correct(self, y: np.ndarray) -> HosmoState:
        """Take the measurement y = xi_e (n,), compute z1..z3 at the current estimate (no integration)."""
        self._y = check_vector("y", y, self.n).copy()
        self._z = self._corrections(self._y)
        return self.state

    def predict(self, dt: float, b: np.ndarray | None = None) -> None:
        """Integrate (3.10) over dt with the known input acceleration b = J_e M^-1 tau (None: zero)."""
        dt = check_dt(dt)
        b = np.zeros(self.n) if b is None else check_vector("b", b, self.n)
        z1, z2, z3 = self._z
        x2_old = self.x2
        self.x2 = self.x2 + dt * (self.x3 + z2 + b)
        self.x1 = self.x1 + dt * (x2_old + z1)
        self.x3 = self.x3 + dt * z3
        self._z = self._corrections(self._y)

    def update(self, dt: float, y: np.ndarray, b: np.ndarray | None = None) -> HosmoState:
        """correct(y) then predict(dt, b); returns the state after the step."""
        self.correct(y)
        self.predict(dt, b)
        return self.state

    @property
    def state(self) -> HosmoState:
        z1, z2, z3 = self._z
        return HosmoState(self.x1.copy(), self.x2.copy(), self.x3.copy(), z1, z2, z3)

    def terms(self, x1_d, x1_d_dot, x1_d_ddot, je_inv: np.ndarray) -> HosmoTerms:
        """HosmoTerms for the surfaces (3.15)/(4.35) and inputs (3.17)/(4.37) at the current estimate."""
        z1, z2, _ = self._z
        n = self.n
        return HosmoTerms(
            self.x1.copy(),
            self.x2.copy(),
            self.x3.copy(),
            z1,
            z2,
            check_vector("x1_d", x1_d, n),
            check_vector("x1_d_dot", x1_d_dot, n),
            check_vector("x1_d_ddot", x1_d_ddot, n),
            je_inv,
        )


def measurement(x: np.ndarray) -> np.ndarray:
    """xi_e = [eta1, eta2 (zyx Euler of the base quaternion), q] of a configuration x = [eta1, p, q]."""
    from vehicle.so3 import euler_from_quaternion

    x = np.asarray(x, dtype=float)
    return np.concatenate([x[0:3], euler_from_quaternion(x[3:7] / np.linalg.norm(x[3:7])), x[7:]])


def input_acceleration(je: np.ndarray, M: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """b = J_e M^-1 tau, the known input term of (3.10) (M the nominal mass matrix)."""
    return je @ np.linalg.solve(M, tau)


def zeta_estimate(je_inv: np.ndarray, x2_hat: np.ndarray) -> np.ndarray:
    """zeta_hat = J_e^-1 x2_hat, the velocity estimate of (5.4)."""
    return je_inv @ x2_hat
