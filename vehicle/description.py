"""Eelume vehicle descriptions as data: Tables 2.2, 2.3 and 7.1 of the thesis (Section 2.2).

A `Description` is a frozen dataclass: per link length, mass, radius; per joint its axis; per thruster the
link it sits on, its position along that link's x axis measured from the link centre, its unit direction in
the link frame and its maximum thrust; the joint torque limit; the joint mode; and which link is the base
of the Pinocchio tree (1, or the centre link 5).

The thesis gives no axial thruster positions. Ours are in `THRUSTER_TABLE_2020` / `THRUSTER_TABLE_2016` below
(fractions of the link length, on the link axis), stated again in docs/physics.md. Because every thruster acts
through its link's axis, the straight robot has no roll authority (the thesis's I-shape roll singularity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

N_LINKS = 9
N_JOINTS = N_LINKS - 1
JOINT_AXES = (
    "z",
    "y",
    "z",
    "y",
    "z",
    "y",
    "z",
    "y",
)  # joints 1, 3, 5, 7 about z; 2, 4, 6, 8 about y (Sec. 2.2)

_S = 1.0 / math.sqrt(2.0)  # the 2020 (X,±Z) thrusters are tilted 45 deg

# (link, position along the link as a fraction of its length from the centre, direction in the link frame)
# 2020, Table 2.3: links 3 and 5: (X,Z), (X,-Z), Y, -Y; link 7: (X,-Z), (X,Z), -Y, Y.
THRUSTER_TABLE_2020: tuple[tuple[int, float, tuple[float, float, float]], ...] = (
    (3, +0.3, (_S, 0.0, _S)),
    (3, -0.3, (_S, 0.0, -_S)),
    (3, +0.3, (0.0, 1.0, 0.0)),
    (3, -0.3, (0.0, -1.0, 0.0)),
    (5, +0.3, (_S, 0.0, _S)),
    (5, -0.3, (_S, 0.0, -_S)),
    (5, +0.3, (0.0, 1.0, 0.0)),
    (5, -0.3, (0.0, -1.0, 0.0)),
    (7, +0.3, (_S, 0.0, -_S)),
    (7, -0.3, (_S, 0.0, _S)),
    (7, +0.3, (0.0, -1.0, 0.0)),
    (7, -0.3, (0.0, 1.0, 0.0)),
)
# 2016, Table 2.2: link 3: Z, Y; link 5: X, X, Z; link 7: Y, Z.
THRUSTER_TABLE_2016: tuple[tuple[int, float, tuple[float, float, float]], ...] = (
    (3, +0.3, (0.0, 0.0, 1.0)),
    (3, -0.3, (0.0, 1.0, 0.0)),
    (5, +0.3, (1.0, 0.0, 0.0)),
    (5, -0.3, (1.0, 0.0, 0.0)),
    (5, 0.0, (0.0, 0.0, 1.0)),
    (7, +0.3, (0.0, 1.0, 0.0)),
    (7, -0.3, (0.0, 0.0, 1.0)),
)


@dataclass(frozen=True)
class Link:
    """One cylindrical link (thesis Section 2.2): length [m], mass [kg], radius [m]."""

    length_m: float
    mass_kg: float
    radius_m: float


@dataclass(frozen=True)
class Thruster:
    """One thruster: on `link` (1-based), at x = `position_m` along the link axis from its centre, pushing
    along the unit vector `direction` (link frame), up to `max_thrust_n`."""

    link: int
    position_m: float
    direction: tuple[float, float, float]
    max_thrust_n: float


@dataclass(frozen=True)
class Description:
    """A vehicle as data (thesis Tables 2.2, 2.3, 7.1). Immutable; `with_base(k)` gives the same robot rooted
    at link k."""

    name: str
    links: tuple[Link, ...]
    joint_axes: tuple[str, ...]
    thrusters: tuple[Thruster, ...]
    joint_torque_limit_nm: float
    joint_mode: str  # 'torque' (2020) or 'position' (2016: internal P controller, Section 2.3.1)
    base_link: int = 1
    notes: str = field(default="", compare=False)

    def __post_init__(self):
        if len(self.links) != N_LINKS:
            raise ValueError(f"Description.links: expected {N_LINKS} links, got {len(self.links)}")
        if tuple(self.joint_axes) != JOINT_AXES[: len(self.joint_axes)] or len(self.joint_axes) != N_JOINTS:
            raise ValueError(f"Description.joint_axes: expected {JOINT_AXES}, got {self.joint_axes}")
        if self.base_link not in (1, 5):
            raise ValueError(f"Description.base_link: must be 1 or 5, got {self.base_link!r}")
        if self.joint_mode not in ("torque", "position"):
            raise ValueError(
                f"Description.joint_mode: must be 'torque' or 'position', got {self.joint_mode!r}"
            )
        if not (math.isfinite(self.joint_torque_limit_nm) and self.joint_torque_limit_nm > 0):
            raise ValueError(
                f"Description.joint_torque_limit_nm: expected > 0, got {self.joint_torque_limit_nm}"
            )
        for i, link in enumerate(self.links, 1):
            for name in ("length_m", "mass_kg", "radius_m"):
                value = getattr(link, name)
                if not (math.isfinite(value) and value > 0):
                    raise ValueError(
                        f"Description.links[{i}].{name}: expected a finite value > 0, got {value!r}"
                    )
        for k, th in enumerate(self.thrusters, 1):
            if not 1 <= th.link <= N_LINKS:
                raise ValueError(f"Description.thrusters[{k}].link: expected 1..{N_LINKS}, got {th.link!r}")
            half = self.links[th.link - 1].length_m / 2
            if not abs(th.position_m) <= half:
                raise ValueError(
                    f"Description.thrusters[{k}].position_m: {th.position_m} is off link {th.link}"
                )
            norm = math.sqrt(sum(c * c for c in th.direction))
            if len(th.direction) != 3 or abs(norm - 1.0) > 1e-9:
                raise ValueError(
                    f"Description.thrusters[{k}].direction: expected a unit 3-vector, got {th.direction}"
                )
            if not (math.isfinite(th.max_thrust_n) and th.max_thrust_n > 0):
                raise ValueError(
                    f"Description.thrusters[{k}].max_thrust_n: expected > 0, got {th.max_thrust_n}"
                )

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def n_joints(self) -> int:
        return len(self.joint_axes)

    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters)

    @property
    def total_mass_kg(self) -> float:
        return sum(link.mass_kg for link in self.links)

    @property
    def total_length_m(self) -> float:
        return sum(link.length_m for link in self.links)

    @property
    def max_thrust_n(self) -> float:
        """The largest thruster's maximum thrust [N]."""
        return max(th.max_thrust_n for th in self.thrusters)

    def with_base(self, base_link: int) -> Description:
        return replace(self, base_link=base_link)


def _make(name, lengths, masses, radius, table, max_thrust, torque_limit, mode, base_link, notes=""):
    pairs = zip(lengths, masses, strict=True)
    links = tuple(Link(float(length), float(mass), float(radius)) for length, mass in pairs)
    thrusters = tuple(
        Thruster(link, frac * lengths[link - 1], tuple(float(c) for c in d), float(max_thrust))
        for link, frac, d in table
    )
    return Description(name, links, JOINT_AXES, thrusters, float(torque_limit), mode, base_link, notes)


def eelume_2020(base_link: int = 5) -> Description:
    """Eelume 2020 (thesis Table 2.3): radius 0.1 m, 12 thrusters of about 60 N, joint torques within 16 Nm,
    torque-controlled joints; 6.15 m, 194.1 kg. Base link 5 (the centre link) by default (Section 2.4)."""
    return _make(
        "eelume_2020",
        (0.84, 0.08, 1.38, 0.08, 1.63, 0.08, 1.38, 0.08, 0.60),
        (26.4, 2.6, 43.5, 2.6, 51.3, 2.6, 43.5, 2.6, 19.0),
        0.10,
        THRUSTER_TABLE_2020,
        60.0,
        16.0,
        "torque",
        base_link,
    )


def eelume_2016(base_link: int = 1) -> Description:
    """Eelume 2016 (thesis Table 2.2): radius 0.09 m, 7 thrusters of about 50 N, internal P position
    controllers on the joints (Section 2.3.1); 3.37 m, 85.6 kg. Base link 1 by default (Chapters 3-5)."""
    return _make(
        "eelume_2016",
        (0.62, 0.10, 0.59, 0.10, 0.80, 0.10, 0.59, 0.10, 0.37),
        (15.8, 2.5, 15.0, 2.5, 20.4, 2.5, 15.0, 2.5, 9.4),
        0.09,
        THRUSTER_TABLE_2016,
        50.0,
        16.0,
        "position",
        base_link,
        notes="The thesis gives no 2016 joint torque limit; 16 Nm (the 2020 figure) is our assumption.",
    )


def eelume_2016_short(base_link: int = 1) -> Description:
    """Eelume 2016 with the 20 % shorter links of thesis Table 7.1 (the 'true' plant of Section 7.4.3)."""
    return _make(
        "eelume_2016_short",
        (0.50, 0.08, 0.47, 0.08, 0.64, 0.08, 0.47, 0.08, 0.30),
        (12.6, 2.0, 12.0, 2.0, 16.3, 2.0, 12.0, 2.0, 7.5),
        0.09,
        THRUSTER_TABLE_2016,
        50.0,
        16.0,
        "position",
        base_link,
        notes="Table 7.1 keeps the 0.09 m radius of Table 2.2.",
    )


DESCRIPTIONS = {
    "eelume_2020": eelume_2020,
    "eelume_2016": eelume_2016,
    "eelume_2016_short": eelume_2016_short,
}


def by_name(name: str, base_link: int | None = None) -> Description:
    """A description by its name ('eelume_2020', 'eelume_2016', 'eelume_2016_short'), for scenario files."""
    if name not in DESCRIPTIONS:
        raise ValueError(f"vehicle name: unknown {name!r}; expected one of {sorted(DESCRIPTIONS)}")
    return DESCRIPTIONS[name]() if base_link is None else DESCRIPTIONS[name](base_link)


def with_options(
    desc: Description, joint_mode: str = "", max_thrust_n: float = 0.0, joint_torque_limit_nm: float = 0.0
) -> Description:
    """`desc` with a scenario's [vehicle] options: joint_mode 'torque' | 'position' ('' keeps the
    description's), max_thrust_n [N] > 0 the limit of every thruster, joint_torque_limit_nm [Nm] > 0 that of
    every joint (0 keeps the description's), e.g. the 2016 robot of Section 7.4: torque-driven joints and
    thrusters limited at 100 N."""
    if joint_mode not in ("", "torque", "position"):
        raise ValueError(f"joint_mode: must be '', 'torque' or 'position', got {joint_mode!r}")
    for name, value in (("max_thrust_n", max_thrust_n), ("joint_torque_limit_nm", joint_torque_limit_nm)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name}: expected >= 0 (0 keeps the description's), got {value!r}")
    if joint_mode:
        desc = replace(desc, joint_mode=joint_mode)
    if joint_torque_limit_nm > 0.0:
        desc = replace(desc, joint_torque_limit_nm=float(joint_torque_limit_nm))
    if max_thrust_n > 0.0:
        desc = replace(
            desc, thrusters=tuple(replace(th, max_thrust_n=float(max_thrust_n)) for th in desc.thrusters)
        )
    return desc


def from_section(section, plant: bool = False) -> Description:
    """The Description a scenario's [vehicle] mapping names (ops.scenario_sections.VehicleSection): `model`
    (the controller's) or, with plant=True, `plant_model` ('' = model), at `base_link`, with the options
    `joint_mode`, `max_thrust_n` and `joint_torque_limit_nm` (with_options) applied to both."""
    section = section or {}
    name = (section.get("plant_model") if plant else "") or section.get("model", "eelume_2020")
    desc = by_name(name, section.get("base_link"))
    return with_options(
        desc,
        section.get("joint_mode", ""),
        float(section.get("max_thrust_n", 0.0)),
        float(section.get("joint_torque_limit_nm", 0.0)),
    )
