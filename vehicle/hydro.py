"""Hydrodynamic parameters and per-link force laws (thesis Table 2.1, eq. (2.1)).

Everything here works on all 9 links at once (arrays of shape (9, ...)), in each link's body frame at its
centre (its centre of buoyancy). Our reading of the per-link model of the thesis's reference [65] (the thesis
does not print its formulas), in one place:

- added mass  M_A = diag(α·C_a·m_f, C_a·m_f, C_a·m_f, 0, C_a·m_f·L²/12, C_a·m_f·L²/12),  m_f = ρπr²L;
- linear drag  D_L = diag(β·d_l, d_l, d_l, γ·d_l·r², d_l·L²/12, d_l·L²/12),  d_l = ½ρ·C_dl·2r·L·(1 m/s);
- quadratic drag on the relative velocity ν_r = ν − [Rᵀv_c; 0]: surge −½ρ·C_dx·πr²·|u|u, roll
  −½ρ·C_dφ·2πrL·r³·|p|p, and cross-flow in y and z integrated along the link,
  f_y = −½ρ·C_dc·2r ∫ |v + x r|(v + x r) dx, with its moment (z likewise with w − x q), by Gauss strips;
- restoring: weight m·g at the centre of gravity (lab: `cg_offset_m` below the centre), buoyancy
  `buoyancy_factor`·m·g at the centre (the tables are built with m ≈ ρπr²L, so the displaced volume is m/ρ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hydro:
    """Table 2.1 coefficients, water, the switches and the lab's restoring offsets. Immutable."""

    c_a: float = 1.0  # added mass coefficient of the cross section
    c_dx: float = 0.2  # non-linear drag in surge
    c_dphi: float = 0.1  # non-linear drag in roll
    c_dc: float = 0.5  # non-linear cross-flow drag
    c_dl: float = 0.1  # linear cross-sectional drag
    alpha: float = 0.2  # added mass ratio in surge
    beta: float = 0.1  # linear drag ratio in surge
    gamma: float = 0.1  # linear drag ratio in roll
    rho_kg_m3: float = 1000.0
    g_m_s2: float = 9.81
    added_mass: bool = True
    drag: bool = True
    restoring: bool = True
    buoyancy_factor: float = 1.0  # buoyancy / weight of each link (1 = neutral, the thesis's simulations)
    cg_offset_m: float = 0.0  # centre of gravity this far below the centre of buoyancy (link -z) [m]

    def __post_init__(self):
        for name in ("c_a", "c_dx", "c_dphi", "c_dc", "c_dl", "alpha", "beta", "gamma", "g_m_s2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"Hydro.{name}: expected a finite value >= 0, got {value!r}")
        if not (math.isfinite(self.rho_kg_m3) and self.rho_kg_m3 > 0.0):
            raise ValueError(f"Hydro.rho_kg_m3: expected > 0, got {self.rho_kg_m3!r}")
        if not (math.isfinite(self.buoyancy_factor) and 0.5 <= self.buoyancy_factor <= 1.5):
            raise ValueError(
                f"Hydro.buoyancy_factor: expected within [0.5, 1.5], got {self.buoyancy_factor!r}"
            )
        if not (math.isfinite(self.cg_offset_m) and abs(self.cg_offset_m) <= 0.05):
            raise ValueError(f"Hydro.cg_offset_m: expected within ±0.05 m, got {self.cg_offset_m!r}")


def added_mass_matrices(lengths, radii, hydro: Hydro) -> np.ndarray:
    """(n, 6, 6) added mass of each link in its frame at its centre; zeros when switched off."""
    length, r = np.asarray(lengths, float), np.asarray(radii, float)
    out = np.zeros((len(length), 6, 6))
    if not hydro.added_mass:
        return out
    mf = hydro.c_a * hydro.rho_kg_m3 * math.pi * r**2 * length
    diag = np.stack([hydro.alpha * mf, mf, mf, 0 * mf, mf * length**2 / 12, mf * length**2 / 12], axis=1)
    out[:, range(6), range(6)] = diag
    return out


# Cross-flow integrals by Gauss-Legendre strips: exact while the local velocity keeps one sign along the link
# (the integrand is then a polynomial of degree <= 3), within 5e-4 of the integral's scale (b²h³ + a²h) when
# it changes sign; every strip's force opposes its own velocity, so the drag power stays <= 0 exactly.
N_STRIPS = 12
_XI, _W = np.polynomial.legendre.leggauss(N_STRIPS)


@dataclass(frozen=True, eq=False)
class DragCoefficients:
    """Per-link constants of the drag laws, precomputed by `drag_coefficients` (n links, K strips)."""

    linear: np.ndarray  # (n, 6) diagonal of D_L
    quadratic: np.ndarray  # (n, 6) ½ρ C_dx π r² (surge), ½ρ C_dφ 2π r L r³ (roll), zeros elsewhere
    strip_x: np.ndarray  # (n, 2, K) strip positions x along the link for the y flow, −x for the z flow
    strip_w: np.ndarray  # (n, 2, 2, K) weights giving (f_y, m_z) and (f_z, m_y) from |s|s at the strips
    strip_s: np.ndarray  # (n, 6, 2K) ν_r -> the strips' flow s = [v + x r; w − x q] (one matmul per link)
    strip_map: np.ndarray  # (n, 2K, 6) |s|s at the strips -> the cross-flow wrench (strip_w, scattered)


def drag_coefficients(lengths, radii, hydro: Hydro) -> DragCoefficients:
    length, r = np.asarray(lengths, float), np.asarray(radii, float)
    rho = hydro.rho_kg_m3
    dl = 0.5 * rho * hydro.c_dl * 2 * r * length
    linear = np.stack(
        [hydro.beta * dl, dl, dl, hydro.gamma * dl * r**2, dl * length**2 / 12, dl * length**2 / 12], 1
    )
    quadratic = np.zeros((len(length), 6))
    quadratic[:, 0] = 0.5 * rho * hydro.c_dx * math.pi * r**2
    quadratic[:, 3] = 0.5 * rho * hydro.c_dphi * 2 * math.pi * r * length * r**3
    half = (length / 2)[:, None]
    k = (0.5 * rho * hydro.c_dc * 2 * r)[:, None]
    x = half * _XI[None, :]  # (n, K)
    w = k * half * _W[None, :]  # ½ρ C_dc 2r × Gauss weight × half length
    # y flow v + x r: f_y = −Σ w|s|s, m_z = ∫ x f_y = −Σ w x|s|s;  z flow w − x q: f_z = −Σ w|s|s,
    # m_y = −∫ x f_z = +Σ w x|s|s
    strip_x = np.stack([x, -x], axis=1)
    strip_w = np.stack([np.stack([-w, -w * x], axis=1), np.stack([-w, w * x], axis=1)], axis=1)
    n, K = x.shape
    strip_s = np.zeros((n, 6, 2 * K))
    strip_s[:, 1, :K] = 1.0
    strip_s[:, 5, :K] = strip_x[:, 0]
    strip_s[:, 2, K:] = 1.0
    strip_s[:, 4, K:] = strip_x[:, 1]
    strip_map = np.zeros((n, 2 * K, 6))
    strip_map[:, :K, 1], strip_map[:, :K, 5] = strip_w[:, 0, 0], strip_w[:, 0, 1]
    strip_map[:, K:, 2], strip_map[:, K:, 4] = strip_w[:, 1, 0], strip_w[:, 1, 1]
    out = DragCoefficients(linear, quadratic, strip_x, strip_w, strip_s, strip_map)
    for a in (linear, quadratic, strip_x, strip_w, strip_s, strip_map):
        a.setflags(write=False)
    return out


def drag_wrenches(nu_r: np.ndarray, c: DragCoefficients) -> np.ndarray:
    """(n, 6) drag wrench [force; moment] on each link at its centre, body frame, for relative velocities
    ν_r (n, 6) (module docstring). The drag power ν_rᵀ w is never positive."""
    s = nu_r[:, None, :] @ c.strip_s  # (n, 1, 2K): cross-flow at the strips, (v, w) + (r, q) × (x, −x)
    f = (np.abs(s) * s) @ c.strip_map  # (n, 1, 6): (f_y, m_z) and (f_z, m_y)
    return f[:, 0] - (c.linear + c.quadratic * np.abs(nu_r)) * nu_r  # + linear, quadratic surge and roll
