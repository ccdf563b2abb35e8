"""Every gain set the thesis prints, as named data (Tables 3.1, 3.2, 4.1, 4.2, 5.1, 5.6, 6.1-6.4, 7.2-7.5,
7.8-7.11 and the gains in Sections 3.3.2, 4.3.1, 6.2.2, 7.4.2, 7.4.3).

    from controller import presets, laws
    p = presets.get("table_6_1")          # Preset(name, law, params, table, section, vehicle, case, ...)
    law = laws.make(p.law, p)              # or laws.make("gsta_adaptive", "table_6_1")

Multi-column tables get one preset per column, keyed table_<x>_<y>_<case>[_hosmo]; a column that lists a
HOSMO gain L also gets a `_hosmo` variant (surface (3.15)/(4.35), observer "hosmo", hosmo_L = L).
Vectors are written as in the thesis: v(a, b) = [a e_6, b e_8] (6 base + 8 joint values).

What the thesis does not print, and what we chose (docs/controllers.md): alpha_m for Tables 3.1/3.2 (0.005,
from Section 3.3.2); the initial adaptive gains (0, except Tables 6.1/6.2: [20, 20, 20, 10, 20, 20, 3 e8],
see there); K_p, K_q of (6.43): SURFACE_6_43, one reconstructed surface for every Chapter 6 preset on it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from controller.laws.fl import FlParams
from controller.laws.gsta import GstaParams
from controller.laws.gsta_adaptive import GstaAdaptiveParams
from controller.laws.pid import PidParams
from controller.laws.smc import SmcParams
from controller.laws.sta import StaParams

N = 14


def v(base: float, joints: float) -> tuple[float, ...]:
    """[base e_6, joints e_8]^T."""
    return (float(base),) * 6 + (float(joints),) * 8


def e14(value: float) -> tuple[float, ...]:
    """value e_14^T."""
    return (float(value),) * N


@dataclass(frozen=True)
class Preset:
    """One printed gain set. law: a controller.laws name; params: that law's params dataclass; table:
    "Table 6.1" or "Section 3.3.2"; vehicle: "eelume_2016" | "eelume_2020"; case: the test case; source:
    "simulation" | "experiment"; observer: "any" (velocity from the EKF / truth) or "hosmo"; hosmo_L: the
    HOSMO gain L printed beside it (None if none)."""

    name: str
    law: str
    params: Any
    table: str
    section: str
    vehicle: str
    case: str
    source: str
    observer: str = "any"
    hosmo_L: float | None = None
    notes: str = ""


PRESETS: dict[str, Preset] = {}


def _add(p: Preset) -> None:
    if p.name in PRESETS:
        raise RuntimeError(f"duplicate preset {p.name}")
    PRESETS[p.name] = p


def _columns(prefix, law, table, section, vehicle, source, columns, notes=""):
    """columns: (case, params, L or None, hosmo_only)."""
    for case, params, L, hosmo_only in columns:
        if not hosmo_only:
            _add(
                Preset(
                    f"{prefix}_{case}", law, params, table, section, vehicle, case, source, "any", L, notes
                )
            )
        if L is not None:
            hp = params if law == "pid" else replace(params, surface="hosmo")
            _add(
                Preset(
                    f"{prefix}_{case}_hosmo",
                    law,
                    hp,
                    table,
                    section,
                    vehicle,
                    case + " w/HOSMO",
                    source,
                    "hosmo",
                    L,
                    notes,
                )
            )


# ---- Chapter 3: STA with adaptive gains, Eelume 2016, quaternion surface (3.5) / HOSMO surface (3.15)

_add(
    Preset(
        "section_3_3_2",
        "sta_adaptive",
        StaParams(eps=1e-4, lam=v(0.1, 5.0), gamma1=1.0, omega1=8.0, alpha_m=0.005, surface="quaternion"),
        "Section 3.3.2",
        "3.3.2",
        "eelume_2016",
        "optimal performance",
        "simulation",
    )
)

_A_M3 = 0.005  # alpha_m is not in Tables 3.1/3.2: Section 3.3.2's value


def _sta3(omega1):
    return StaParams(eps=1e-6, lam=0.05, gamma1=0.5, omega1=omega1, alpha_m=_A_M3, surface="quaternion")


for _tab, _sec, _src, _L in (("3_1", "3.3.3", "simulation", 0.1), ("3_2", "3.4.1", "experiment", 0.01)):
    _columns(
        f"table_{_tab}",
        "sta_adaptive",
        f"Table {_tab.replace('_', '.')}",
        _sec,
        "eelume_2016",
        _src,
        [
            ("c_shape", _sta3(0.4), _L, False),
            ("moving_head", _sta3(0.4), None, False),
            ("moving_head", _sta3(0.2), _L, True),
        ],
        notes="alpha_m not printed: 0.005 from Section 3.3.2",
    )

# ---- Chapter 4: GSTA, Eelume 2016, quaternion surface (4.6) with (4.11) / HOSMO surface (4.35) with (4.37)

_add(
    Preset(
        "section_4_3_1",
        "gsta",
        GstaParams(k1=5.0, k2=0.0002, beta=15.0, surface="quaternion"),
        "Section 4.3.1",
        "4.3.1",
        "eelume_2016",
        "optimal performance",
        "simulation",
    )
)


def _gsta4(k1, beta):
    return GstaParams(k1=k1, k2=0.0006, beta=beta, surface="quaternion")


for _tab, _sec, _src, _Lc in (("4_1", "4.3.2", "simulation", 0.1), ("4_2", "4.4.1", "experiment", 0.01)):
    _columns(
        f"table_{_tab}",
        "gsta",
        f"Table {_tab.replace('_', '.')}",
        _sec,
        "eelume_2016",
        _src,
        [
            ("c_shape", _gsta4(1.0, 24.0), _Lc, False),
            ("moving_head", _gsta4(1.0, 24.0), _Lc, False),
            ("i_shape", _gsta4(2.0, 12.0), None, False),
            ("i_shape", _gsta4(1.0, 3.0), 0.1, True),
        ],
    )

# ---- Chapter 5: PID (5.1) / (5.4), Eelume 2016

for _tab, _sec, _src in (("5_1", "5.2", "simulation"), ("5_6", "5.3.1", "experiment")):
    _pid5 = PidParams(kp=20.0, kd=0.4, ki=0.1, surface="none")
    _columns(
        f"table_{_tab}",
        "pid",
        f"Table {_tab.replace('_', '.')}",
        _sec,
        "eelume_2016",
        _src,
        [("c_shape", _pid5, 0.01, False), ("moving_head", _pid5, 0.01, False)],
    )

# ---- Chapter 6: adaptive GSTA, virtual-reference surface (6.43)

# (6.43), reconstructed, one surface for every Chapter 6 law on it: Sections 6.3.1 and 6.4 ("For both the STA
# with adaptive gains and the GSTA, we used the sliding surface defined in (6.43)") compare the adaptive GSTA,
# the STA and the GSTA on the same surface. Lambda = diag(K_p R_I^B(p), sgn(eta_tilde) I3, K_q): the
# orientation block as printed (K_o = 1, no gain); K_p and K_q are positive definite but not printed anywhere:
# ours, K_p = K_q = I, the identity the printed orientation block has. (Measured, inspection_2020_short, ops
# run, 20 s: with 1 the position RMSE ranks AGSTA < GSTA < STA as Table 6.5 does, with 0.5 in the same
# order but 1.1-1.35x larger; the earlier K_p = K_q = K_o = 5 for Tables 6.1/6.2 alone put the STA ahead of
# the GSTA.)
SURFACE_6_43 = {"surface_kp": 1.0, "surface_kq": 1.0, "surface_ko": 1.0}

_add(
    Preset(
        "section_6_2_2",
        "gsta_adaptive",
        GstaAdaptiveParams(
            eps=None,
            beta=80.0,
            lam=v(0.1, 10.0),
            gamma1=1.0,
            omega1=2.0,
            omega2=2.0,
            gamma2=(4e-10,) * 3 + (8e-9,) * 3 + (4e-10,) * 8,
            alpha_m=v(5e-3, 5e-6),
            surface="virtual",
            **SURFACE_6_43,
        ),
        "Section 6.2.2",
        "6.2.2",
        "eelume_2016",
        "transport then inspection",
        "simulation",
        notes="eps = omega2/(2 omega1) sqrt(gamma2/gamma1) (Theorem 6.1)",
    )
)
_add(
    Preset(
        "section_6_2_2_gsta",
        "gsta",
        GstaParams(k1=5.0, k2=0.02, beta=80.0, surface="virtual", **SURFACE_6_43),
        "Section 6.2.2",
        "6.2.2",
        "eelume_2016",
        "transport then inspection",
        "simulation",
        notes="the constant-gain GSTA compared with the adaptive GSTA",
    )
)

_INSP = ("6.3", "eelume_2020", "inspection", "simulation and experiment")
# Not printed for Tables 6.1/6.2, our reconstruction (docs/controllers.md): the starting gains k1(0) =
# alpha(0) = [20 (x, y, z), 10 (roll), 20 (pitch, yaw), 3 (joints)]: large enough that the base errors stay
# small from the start (the adaptation only adds where it must), small enough not to chatter. The centre
# link's roll (the C-shape's twist: small inertia, no added mass) and the joints are the fast modes: roll >=
# 15 or joints >= 5 (GSTA), and the monotone (6.51)/(3.28) gains grow without end on the inspection case's
# moving head (measured with the earlier K = 5 surface: joints 5 -> roll gain 10 -> 44 in 120 s, thrust at the
# 60 N limit). Not solved by any start: the lab profile (thruster lag), where the roll gain keeps growing
# (docs/controllers.md). The thesis does not print its own starting gains.
_START6 = (20.0, 20.0, 20.0, 10.0, 20.0, 20.0) + (3.0,) * 8  # x, y, z, roll, pitch, yaw, q1..q8
_NOTE6 = (
    "K_p = K_q = 1 of (6.43) and the starting gains [20, 20, 20, 10, 20, 20, 3 e8] are our "
    "reconstruction (controller/presets.py comment, docs/controllers.md)"
)
_add(
    Preset(
        "table_6_1",
        "gsta_adaptive",
        GstaAdaptiveParams(
            eps=1e-5,
            lam=0.1,
            gamma1=1.0,
            omega1=v(1.0, 0.01),
            beta=v(5.0, 1.0),
            alpha_m=0.05,
            surface="virtual",
            k1_0=_START6,
            **SURFACE_6_43,
        ),
        "Table 6.1",
        *_INSP,
        notes=_NOTE6,
    )
)
_add(
    Preset(
        "table_6_2",
        "sta_adaptive",
        StaParams(
            eps=1e-5,
            lam=0.1,
            gamma1=1.0,
            omega1=v(1.0, 0.01),
            alpha_m=0.05,
            surface="virtual",
            alpha0=_START6,
            **SURFACE_6_43,
        ),
        "Table 6.2",
        *_INSP,
        notes=_NOTE6,
    )
)
_add(
    Preset(
        "table_6_3",
        "gsta",
        GstaParams(k1=v(2.0, 1.0), k2=v(0.004, 0.002), beta=v(80.0, 15.0), surface="virtual", **SURFACE_6_43),
        "Table 6.3",
        *_INSP,
        notes="K_p = K_q = 1 of (6.43): our reconstruction",
    )
)
_add(
    Preset(
        "table_6_4",
        "pid",
        PidParams(kp=v(250.0, 20.0), kd=v(80.0, 5.0), ki=v(5.0, 1.0), surface="none"),
        "Table 6.4",
        *_INSP,
        notes="PID (5.1)",
    )
)

# ---- Chapter 7: SRMTP surface (7.7)

_TP16 = ("7.4.2", "eelume_2016", "task priority (centre pose, front/back pitch-yaw)", "simulation")
_add(
    Preset(
        "section_7_4_2_smc",
        "smc",
        SmcParams(K=v(50.0, 75.0), Kd=v(30.0, 45.0), boundary=0.07),
        "Section 7.4.2",
        *_TP16,
    )
)
_add(
    Preset(
        "section_7_4_2_gsta_adaptive",
        "gsta_adaptive",
        GstaAdaptiveParams(
            eps=1e-5,
            beta=80.0,
            lam=v(0.1, 10.0),
            gamma1=1.0,
            omega1=1.0,
            alpha_m=v(0.005, 5e-5),
            surface="srmtp",
        ),
        "Section 7.4.2",
        *_TP16,
    )
)
_add(
    Preset(
        "section_7_4_2_pid",
        "pid",
        PidParams(kp=250.0, kd=80.0, ki=10.0, surface="srmtp"),
        "Section 7.4.2",
        *_TP16,
        notes="PID (7.30)",
    )
)
_add(Preset("section_7_4_2_fl", "fl", FlParams(kp=10.0), "Section 7.4.2", *_TP16))
_TP16s = ("7.4.3", "eelume_2016_short", "task priority, Table 7.1 plant", "simulation")
_add(
    Preset(
        "section_7_4_3_fl_200",
        "fl",
        FlParams(kp=200.0),
        "Section 7.4.3",
        *_TP16s,
        notes="tasks 2, 3 not fulfilled, input not feasible",
    )
)
_add(
    Preset(
        "section_7_4_3_fl_500",
        "fl",
        FlParams(kp=500.0),
        "Section 7.4.3",
        *_TP16s,
        notes="the gain at which all tasks were fulfilled",
    )
)

for _tab, _src, _sec, lam_j, beta_g, pid in (
    ("7_2", "simulation", "7.5.1", 1.0, v(25.0, 45.0), (v(250.0, 40.0), v(80.0, 10.0), v(15.0, 15.0))),
    ("7_8", "experiment", "7.5", 0.1, v(80.0, 15.0), (v(250.0, 20.0), v(80.0, 10.0), v(15.0, 10.0))),
):
    a, b = _tab.split("_")
    tp = (_sec, "eelume_2020", "task priority (front and back pose)", _src)
    _add(
        Preset(
            f"table_{a}_{b}",
            "gsta_adaptive",
            GstaAdaptiveParams(
                eps=1e-5,
                lam=v(1.0, lam_j),
                gamma1=1.0,
                omega1=v(1.0, 0.1),
                beta=v(3.0, 1.0),
                alpha_m=0.05,
                surface="srmtp",
            ),
            f"Table {a}.{b}",
            *tp,
        )
    )
    b1, b2, b3 = int(b) + 1, int(b) + 2, int(b) + 3
    _add(
        Preset(
            f"table_{a}_{b1}",
            "sta_adaptive",
            StaParams(
                eps=1e-5, lam=v(1.0, lam_j), gamma1=1.0, omega1=v(1.0, 0.1), alpha_m=0.05, surface="srmtp"
            ),
            f"Table {a}.{b1}",
            *tp,
        )
    )
    _add(
        Preset(
            f"table_{a}_{b2}",
            "gsta",
            GstaParams(k1=v(3.0, 1.0), k2=v(0.004, 0.002), beta=beta_g, surface="srmtp"),
            f"Table {a}.{b2}",
            *tp,
        )
    )
    _add(
        Preset(
            f"table_{a}_{b3}",
            "pid",
            PidParams(kp=pid[0], kd=pid[1], ki=pid[2], surface="srmtp"),
            f"Table {a}.{b3}",
            *tp,
            notes="PID (7.30)",
        )
    )


def get(name: str) -> Preset:
    """The preset called `name` (ValueError listing close names if there is none)."""
    try:
        return PRESETS[name]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(name, list(PRESETS), n=3)
        hint = f" (did you mean {close}?)" if close else ""
        raise ValueError(f"preset: unknown {name!r}{hint}") from None


def for_law(law: str) -> list[Preset]:
    """All presets of one law."""
    return [p for p in PRESETS.values() if p.law == law]
