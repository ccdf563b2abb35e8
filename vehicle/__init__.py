"""Eelume vehicle descriptions, Pinocchio model, kinematics and dynamics terms (thesis Ch. 2), and the SO(3)
helpers every package shares (`vehicle.so3`).

Pinocchio style: an immutable `Model` built from a `Description` and a `Hydro`, a mutable `Data`
workspace, and free functions of (model, data, x, zeta, ...).
See docs/ARCHITECTURE.md ("vehicle/ API") and docs/physics.md.

The names below load their submodule on first use (PEP 562), so ``import vehicle.so3`` (the mocap bridge,
ops) does not load Pinocchio.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    ".description": ("JOINT_AXES", "N_JOINTS", "N_LINKS", "THRUSTER_TABLE_2016", "THRUSTER_TABLE_2020",
                     "Description", "Link", "Thruster", "by_name", "eelume_2016", "eelume_2016_short",
                     "eelume_2020"),
    ".dynamics": ("bias", "dynamics_terms", "forward_dynamics", "kinetic_energy", "mass_matrix", "solve_spd"),
    ".hydro": ("Hydro",),
    ".kinematics": ("back_end_jacobian", "end_poses", "front_end_jacobian", "link_jacobians", "link_poses",
                    "link_twists", "thrust_matrix", "thruster_jacobian"),
    ".model": ("NQ", "NV", "Data", "Model", "build", "configuration", "integrate", "neutral"),
}  # fmt: skip
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = [
    "JOINT_AXES", "N_JOINTS", "N_LINKS", "NQ", "NV", "THRUSTER_TABLE_2016", "THRUSTER_TABLE_2020",
    "Data", "Description", "Hydro", "Link", "Model", "Thruster",
    "back_end_jacobian", "bias", "build", "by_name", "configuration", "dynamics_terms", "eelume_2016",
    "eelume_2016_short", "eelume_2020", "end_poses", "forward_dynamics", "front_end_jacobian", "integrate",
    "kinetic_energy", "link_jacobians", "link_poses", "link_twists", "mass_matrix", "neutral", "solve_spd",
    "thrust_matrix", "thruster_jacobian",
]  # fmt: skip
assert sorted(__all__) == sorted(_WHERE)

if TYPE_CHECKING:
    from .description import (
        JOINT_AXES,
        N_JOINTS,
        N_LINKS,
        THRUSTER_TABLE_2016,
        THRUSTER_TABLE_2020,
        Description,
        Link,
        Thruster,
        by_name,
        eelume_2016,
        eelume_2016_short,
        eelume_2020,
    )
    from .dynamics import bias, dynamics_terms, forward_dynamics, kinetic_energy, mass_matrix, solve_spd
    from .hydro import Hydro
    from .kinematics import (
        back_end_jacobian,
        end_poses,
        front_end_jacobian,
        link_jacobians,
        link_poses,
        link_twists,
        thrust_matrix,
        thruster_jacobian,
    )
    from .model import NQ, NV, Data, Model, build, configuration, integrate, neutral  # fmt: skip


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        if name in ("description", "dynamics", "hydro", "kinematics", "model", "so3"):
            return importlib.import_module(f".{name}", __name__)
        raise AttributeError(f"module 'vehicle' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*__all__, "so3"])
