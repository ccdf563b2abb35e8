"""controller.presets: the printed gains, checked against the thesis text itself, and every preset usable.

The gain tables are parsed from the thesis file (tab-separated rows, values like `$[5e_6 \\quad e_8]^T$`,
`$1 \\cdot 10^{-5} e_{14}^T$`, `0.0006`); the parser refuses anything it does not understand, so a changed
text fails loudly rather than passing silently. The thesis text comes from the `thesis` fixture
(tests/conftest.py); the tests that do not read it run everywhere.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from controller import laws, presets
from controller.laws import TrackingError
from controller.laws.base import gain_vector

SYMBOLS = {
    "ε": "eps",
    "λ": "lam",
    "γ_1": "gamma1",
    "ω_1": "omega1",
    "β": "beta",
    "α_m": "alpha_m",
    "k_1": "k1",
    "k_2": "k2",
    "k_p": "kp",
    "k_d": "kd",
    "k_i": "ki",
    "L": "L",
}
TERM = re.compile(r"(\d+(?:\.\d+)?)?\s*(?:\\cdot\s*10\^\{(-?\d+)\})?\s*e_\{?(\d+)\}?")
SCALAR = re.compile(r"^(\d+(?:\.\d+)?)(?:\s*\\cdot\s*10\^\{(-?\d+)\})?$")


def table_rows(thesis: Path, number: str) -> list[list[str]]:
    lines = thesis.read_text(encoding="utf-8").splitlines()
    start = next(i for i, ln in enumerate(lines) if re.match(rf"^\s*Table {re.escape(number)}:", ln))
    rows, i = [], start + 1
    while not lines[i].strip():
        i += 1
    while i < len(lines) and lines[i].strip():
        rows.append(lines[i].split("\t"))
        i += 1
    return rows


def vector(text: str) -> list[float]:
    s = text.strip().strip("$").replace("^T", "").strip()
    s = s.removeprefix("[").removesuffix("]")
    out, pos = [], 0
    for m in TERM.finditer(s):
        gap = s[pos : m.start()].replace("\\quad", "").replace("\\", "").strip()
        if gap:
            raise ValueError(f"cannot parse {text!r} near {gap!r}")
        mant = float(m.group(1)) if m.group(1) else 1.0
        exp = int(m.group(2)) if m.group(2) else 0
        out += [mant * 10.0**exp] * int(m.group(3))
        pos = m.end()
    if s[pos:].strip() or not out:
        raise ValueError(f"cannot parse {text!r}")
    return out


def scalar(text: str) -> float | None:
    s = text.strip().strip("$").strip()
    if s == "HOSMO not used":
        return None
    m = SCALAR.match(s)
    if not m:
        raise ValueError(f"cannot parse {text!r}")
    return float(m.group(1)) * 10.0 ** (int(m.group(2)) if m.group(2) else 0)


def preset_vector(p, name):
    return gain_vector(name, getattr(p.params, name), 14, positive=False)


SINGLE = ["6.1", "6.2", "6.3", "6.4", "7.2", "7.3", "7.4", "7.5", "7.8", "7.9", "7.10", "7.11"]


@pytest.mark.parametrize("number", SINGLE)
def test_single_column_tables_match_the_thesis(number, thesis):
    rows = table_rows(thesis, number)
    assert rows[0][0].strip() == "Gain"
    p = presets.get("table_" + number.replace(".", "_"))
    assert p.table == f"Table {number}"
    checked = 0
    for sym, value in rows[1:]:
        name = SYMBOLS[sym.strip()]
        expect = vector(value)
        assert len(expect) == 14, (number, sym)
        np.testing.assert_allclose(preset_vector(p, name), expect, rtol=1e-12, err_msg=f"{number} {sym}")
        checked += 1
    assert checked == len(rows) - 1 >= 3


MULTI = {
    "3.1": ["c_shape", "moving_head", "moving_head_hosmo"],
    "3.2": ["c_shape", "moving_head", "moving_head_hosmo"],
    "4.1": ["c_shape", "moving_head", "i_shape", "i_shape_hosmo"],
    "4.2": ["c_shape", "moving_head", "i_shape", "i_shape_hosmo"],
    "5.1": ["c_shape", "moving_head"],
    "5.6": ["c_shape", "moving_head"],
}


@pytest.mark.parametrize("number", list(MULTI))
def test_multi_column_tables_match_the_thesis(number, thesis):
    rows = table_rows(thesis, number)
    cases = MULTI[number]
    body = [r for r in rows if r[0].strip() in SYMBOLS]
    assert len(body) >= 4
    for row in body:
        name = SYMBOLS[row[0].strip()]
        values = [scalar(v) for v in row[1:] if v.strip()]
        assert len(values) == len(cases), (number, row)
        for case, value in zip(cases, values, strict=True):
            p = presets.get(f"table_{number.replace('.', '_')}_{case}")
            if name == "L":
                assert p.hosmo_L == value, (number, case)
                if value is not None and not case.endswith("hosmo"):
                    assert presets.get(p.name + "_hosmo").hosmo_L == value
            else:
                np.testing.assert_allclose(
                    preset_vector(p, name), value, rtol=1e-12, err_msg=f"{number} {case} {name}"
                )


def test_section_gains_match_the_thesis_text(thesis):
    text = thesis.read_text(encoding="utf-8")
    assert r"$\varepsilon_1 = [0.0001e_{14}]^T$, $\lambda_1 = [0.1e_6 \quad 5e_8]^T$" in text
    p = presets.get("section_3_3_2").params
    assert (p.eps, p.omega1, p.alpha_m) == (1e-4, 8.0, 0.005) and p.lam == presets.v(0.1, 5.0)
    assert r"$k_1 = [5e_{14}]^T$, $k_2 = [0.0002e_{14}]^T$ and $\beta_{\text{GSTA}} = [15e_{14}]^T$" in text
    p = presets.get("section_4_3_1").params
    assert (p.k1, p.k2, p.beta) == (5.0, 0.0002, 15.0)
    assert r"$K = \text{diag}(50e_6, 75e_8)$ and $K_d = \text{diag}(30e_6, 45e_8)$" in text
    p = presets.get("section_7_4_2_smc").params
    assert p.K == presets.v(50, 75) and p.Kd == presets.v(30, 45) and p.boundary == 0.07
    assert "$k_p = 250$, $k_d = 80$ and $k_i = 10$" in text
    p = presets.get("section_7_4_2_pid").params
    assert (p.kp, p.kd, p.ki, p.surface) == (250.0, 80.0, 10.0, "srmtp")


def test_theorem_6_1_eps_of_section_6_2_2():
    """eps = omega2 / (2 omega1) sqrt(gamma2 / gamma1): 1e-5 for position and joints, 4.47e-5 for attitude."""
    law = laws.make("gsta_adaptive", "section_6_2_2")
    np.testing.assert_allclose(law.eps[:3], 1e-5, rtol=1e-12)
    np.testing.assert_allclose(law.eps[3:6], 0.5 * math.sqrt(8e-9), rtol=1e-12)
    np.testing.assert_allclose(law.eps[6:], 1e-5, rtol=1e-12)


class StandIn:
    def mass_matrix(self, x):
        return np.eye(14) * 50.0

    def bias(self, x, zeta):
        return 10.0 * zeta

    def restoring(self, x):
        return np.zeros(14)


def test_every_preset_is_directly_usable_and_well_formed():
    assert len(presets.PRESETS) >= 45
    x = np.r_[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, np.zeros(8)]
    h = laws.HosmoTerms(*(np.zeros(14) for _ in range(8)), np.eye(14))
    for name, p in presets.PRESETS.items():
        assert p.name == name and p.law in laws.NAMES
        assert p.table.startswith(("Table ", "Section ")) and p.vehicle.startswith("eelume_20")
        assert p.source in ("simulation", "experiment", "simulation and experiment")
        assert (p.observer == "hosmo") == name.endswith("_hosmo")
        if p.observer == "hosmo":
            assert p.hosmo_L is not None and p.hosmo_L > 0
        law = laws.make(p.law, name, model=StandIn())
        for f in ("eps", "lam", "gamma1", "omega1", "beta", "k1", "k2", "kp", "kd", "ki", "K", "Kd"):
            if hasattr(p.params, f) and getattr(p.params, f) is not None:
                g = gain_vector(f, getattr(p.params, f), 14, positive=False)
                assert g.shape == (14,) and np.all(g > 0), (name, f)
        err = TrackingError(
            np.full(14, 0.01),
            np.full(14, 0.02),
            zeta_d=np.zeros(14),
            rotation=np.eye(3),
            zeta_r=np.zeros(14),
            x=x,
            hosmo=h,
        )
        out = law.update(0.0, 0.01, err)
        assert out.tau.shape == (14,) and np.isfinite(out.tau).all(), name


def test_unknown_preset_suggests_close_names():
    with pytest.raises(ValueError, match=r"unknown 'table_6_l' \(did you mean \['table_6_"):
        presets.get("table_6_l")
    assert {p.name for p in presets.for_law("smc")} == {"section_7_4_2_smc"}


def test_chapter_6_laws_share_one_surface_6_43():
    """Sections 6.3.1/6.4 compare the adaptive GSTA, the STA and the GSTA on the same (6.43): Lambda =
    diag(K_p R_I^B, sgn(eta_tilde) I3, K_q), no gain on the orientation block. The same tracking error gives
    the same sigma under every Chapter 6 preset (Tables 6.1, 6.2, 6.3 and Section 6.2.2's two)."""
    from controller import surfaces

    names = ("table_6_1", "table_6_2", "table_6_3", "section_6_2_2", "section_6_2_2_gsta")
    x = np.r_[0.1, -0.05, -0.9, surfaces.quaternion_from_euler([0.2, -0.1, 2.9]), np.linspace(-0.3, 0.4, 8)]
    err = surfaces.tracking_error(
        x,
        np.linspace(-0.2, 0.2, 14),
        np.zeros(3),
        surfaces.quaternion_from_euler([0.0, 0.0, -3.0]),
        np.zeros(8),
    )
    assert err.eta_tilde < 0  # the sgn(eta_tilde) branch of (6.43) is exercised too
    sigmas = []
    for name in names:
        p = presets.get(name)
        assert p.params.surface == "virtual"
        law = laws.make(p.law, p)
        np.testing.assert_array_equal(law.ko, 1.0)  # sgn(eta_tilde) I3 as printed: no K_o
        sigmas.append(surfaces.surface("virtual", err, law.kp, law.kq, law.ko)[0])
    for name, s in zip(names[1:], sigmas[1:], strict=True):
        np.testing.assert_array_equal(s, sigmas[0], err_msg=name)
    zr = err.zeta - sigmas[0]
    np.testing.assert_allclose(zr[3:6], err.xi_tilde[3:6])  # zeta_d = 0, eta < 0: -sgn(eta) eps = eps
