"""Control laws (thesis Ch. 3-7) behind one interface: see controller/laws/base.py for the contract.

law = controller.laws.make(name, preset_or_params, n=14, model=None)
law.reset(); out = law.update(t, dt, err)   # LawOutput(tau, sigma, k1, k2)
"""

from __future__ import annotations

import importlib
from typing import Any

from controller.laws.base import (
    NAMES,
    SURFACES,
    HosmoTerms,
    Law,
    LawOutput,
    NominalModel,
    TrackingError,
    VehicleModel,
    params_from,
)

_MODULES = {
    "sta_adaptive": ("controller.laws.sta", "StaAdaptive"),
    "gsta": ("controller.laws.gsta", "Gsta"),
    "gsta_adaptive": ("controller.laws.gsta_adaptive", "GstaAdaptive"),
    "smc": ("controller.laws.smc", "Smc"),
    "pid": ("controller.laws.pid", "Pid"),
    "fl": ("controller.laws.fl", "FeedbackLinearisation"),
}


def law_class(name: str) -> type[Law]:
    """The class implementing law `name`."""
    if name not in _MODULES:
        raise ValueError(f"law: unknown name {name!r} (valid: {', '.join(NAMES)})")
    module, cls = _MODULES[name]
    return getattr(importlib.import_module(module), cls)


def params_type(name: str) -> type:
    """The frozen params dataclass of law `name` (what presets hold and scenarios configure)."""
    return law_class(name).params_type


def make(name: str, preset_or_params: Any, n: int = 14, model: Any = None) -> Law:
    """Build law `name` from a preset key ("table_6_1"), a presets.Preset, a params dataclass or a mapping."""
    cls = law_class(name)
    params = params_from(cls.params_type, preset_or_params, name)
    return cls(params, n=n, model=model)


__all__ = [
    "NAMES",
    "SURFACES",
    "HosmoTerms",
    "Law",
    "LawOutput",
    "NominalModel",
    "TrackingError",
    "VehicleModel",
    "law_class",
    "make",
    "params_type",
]
