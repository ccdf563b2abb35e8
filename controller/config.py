"""The controller process's configuration: the scenario's `[controller]` section (docs/ARCHITECTURE.md).

Keys (all optional; defaults are the 2020 inspection case with the adaptive GSTA of Table 6.1):

    [controller]
    law = "gsta_adaptive"         # one of LAWS or the thesis's AGSTA, STA, GSTA, PID, SMC, FL (any case)
    preset = "table_6_1"          # a controller.presets key for that law ("" = the law's own defaults)
    gains = {}                    # law-parameter overrides on top of the preset (e.g. {surface_kp = 0.4})
    observer = "ekf"              # "ekf" (the 2020 rig) | "hosmo" (3.10)-(3.11) | "truth" = "truth-velocity"
    reference = "trajectory"      # "trajectory": the law's surface on the reference; "srmtp": (7.6) tasks
    tasks = "front_back_pose"     # srmtp task set: "front_back_pose" (2.13) | "centre_pitch_yaw" (7.29)
    task_gains = []               # per-task Lambda diagonals; [] = the thesis's values for the task set
    budget_s = 0.001              # compute budget per tick (deadline misses are counted against it)
    max_input_age_s = 0.05        # inputs older than this are dropped (and reported stale)
    zeta_r_dot_tau_s = 0.05       # filter time constant of d/dt zeta_r
    [controller.ekf]              # controller.ekf.EkfParams fields (noise levels, chi-square gates)
    [controller.hosmo]            # L (None: the preset's printed L, else 0.1), wrap_orientation,
                                  # latency_compensation (see HosmoConfig)
    [controller.allocation]       # sigma_eps, lambda_max, saturation, iterations, compensate_coupling
    [controller.srmtp]            # eps, lambda_max, rank_tol of the damped pseudo-inverse

`ControllerConfig.from_mapping(section)` (alias `from_dict`) refuses unknown keys and bad values with
bus.config.ConfigError naming the dotted key (``controller.ekf.gate_positon``). A preset whose surface is
the HOSMO's (3.15)/(4.35) (the ``*_hosmo`` presets) needs ``observer = "hosmo"`` (ConfigError otherwise).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from bus.config import ConfigError, field, from_mapping
from controller.ekf import EkfParams
from controller.srmtp import SrmtpParams

LAWS = ("sta_adaptive", "gsta", "gsta_adaptive", "smc", "pid", "fl")
LAW_ABBREVIATIONS = {
    "agsta": "gsta_adaptive",
    "sta": "sta_adaptive",
    "gsta": "gsta",
    "pid": "pid",
    "smc": "smc",
    "fl": "fl",
}
"""The thesis's names of the laws (adaptive GSTA, the STA with adaptive gains, GSTA, PID, SMC, feedback
linearization) -> LAWS."""


def canonical_law(name: Any) -> Any:
    """The LAWS name of `name`: a LAWS name or a thesis abbreviation, in any case (``"AGSTA"`` ->
    ``"gsta_adaptive"``, ``"Pid"`` -> ``"pid"``); anything else unchanged (refused where it is checked)."""
    if not isinstance(name, str):
        return name
    key = name.strip().lower()
    return LAW_ABBREVIATIONS.get(key, key if key in LAWS else name)


OBSERVERS = ("ekf", "hosmo", "truth", "truth-velocity")
TASK_SETS = ("front_back_pose", "centre_pitch_yaw")
# thesis values: (2.13) Lambda_1 = Lambda_2 = 0.5 I6; (7.29) L_1 = diag(.5,.5,.5,.1,.5,.5), L_2 = L_3 = 0.5 I2
DEFAULT_TASK_GAINS = {
    "front_back_pose": ((0.5,) * 6, (0.5,) * 6),
    "centre_pitch_yaw": ((0.5, 0.5, 0.5, 0.1, 0.5, 0.5), (0.5, 0.5), (0.5, 0.5)),
}
TASK_DIMS = {"front_back_pose": (6, 6), "centre_pitch_yaw": (6, 2, 2)}


@dataclasses.dataclass(frozen=True)
class AllocationConfig:
    """Allocation settings; the limits themselves come from the vehicle description."""

    sigma_eps: float = field(0.05, min=0.0, doc="singular value of T below which damping starts")
    lambda_max: float = field(0.05, min=0.0, doc="maximum damping of the inverse of T")
    saturation: str = field("redistribute", choices=("redistribute", "clip", "scale"))
    iterations: int = field(4, min=0, max=12)
    compensate_coupling: bool = field(True, doc="command tau_q - B_q f (see controller.allocation)")


@dataclasses.dataclass(frozen=True)
class HosmoConfig:
    """The HOSMO (3.10)-(3.11) as the velocity observer (controller.hosmo).

    L: the gain (a scalar or one value per coordinate, > 0); None takes the L printed beside the preset
    (presets.Preset.hosmo_L: 0.1 in Tables 3.1, 4.1, 0.01 in Tables 3.2, 4.2, 5.x), else DEFAULT_L.
    latency_compensation: the mocap position, exposed `age` before the tick, is advanced by age * x2_hat."""

    L: float | tuple[float, ...] | None = None
    wrap_orientation: bool = True
    latency_compensation: bool = True

    DEFAULT_L = 0.1

    def __post_init__(self):
        if self.L is not None:
            vals = self.L if isinstance(self.L, tuple) else (self.L,)
            if not vals or not all(isinstance(v, (int, float)) and 0.0 < v < float("inf") for v in vals):
                raise ConfigError("controller.hosmo.L", f"expected positive finite value(s), got {self.L!r}")

    def gain(self, preset_L: float | None) -> float | tuple[float, ...]:
        """The L to use: this section's, else the preset's printed one, else DEFAULT_L."""
        if self.L is not None:
            return self.L
        return preset_L if preset_L is not None else self.DEFAULT_L


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    law: str = field("gsta_adaptive", choices=LAWS)
    preset: str = "table_6_1"
    gains: dict[str, Any] = field({})
    observer: str = field("ekf", choices=OBSERVERS)
    reference: str = field("trajectory", choices=("trajectory", "srmtp"))
    tasks: str = field("front_back_pose", choices=TASK_SETS)
    task_gains: tuple[tuple[float, ...], ...] = ()
    budget_s: float = field(0.001, min=1e-6, max=1.0)
    max_input_age_s: float = field(0.05, min=0.0, max=10.0)
    zeta_r_dot_tau_s: float = field(0.05, min=0.0, max=10.0)
    ekf: EkfParams = EkfParams()
    hosmo: HosmoConfig = HosmoConfig()
    allocation: AllocationConfig = AllocationConfig()
    srmtp: SrmtpParams = SrmtpParams()

    def __post_init__(self):
        if self.task_gains:
            dims = TASK_DIMS[self.tasks]
            if len(self.task_gains) != len(dims):
                raise ConfigError("controller.task_gains", f"{self.tasks} has {len(dims)} tasks")
            for i, (g, d) in enumerate(zip(self.task_gains, dims, strict=True)):
                if len(g) != d or any(v <= 0 for v in g):
                    raise ConfigError(f"controller.task_gains[{i}]", f"expected {d} positive values, got {g}")
        if self.reference == "trajectory" and self.observer != "hosmo" and self.preset:
            try:
                params = self.law_params()
                params = getattr(params, "params", params)
                if isinstance(params, str):
                    from controller import presets

                    params = presets.get(params).params
            except ValueError:
                return  # an unknown preset or gain is reported where the law is built (named there)
            if getattr(params, "surface", "") == "hosmo":
                raise ConfigError(
                    "controller.observer",
                    f"preset {self.preset!r} uses the HOSMO surface "
                    f"(3.15)/(4.35): set observer = 'hosmo', not {self.observer!r}",
                )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "controller") -> ControllerConfig:
        if isinstance(data, Mapping) and "law" in data:
            data = {**data, "law": canonical_law(data["law"])}
        return from_mapping(cls, data, prefix)

    from_dict = from_mapping

    def lambdas(self) -> tuple[tuple[float, ...], ...]:
        """Lambda diagonals of the SRMTP task set (the thesis's when task_gains is empty)."""
        return self.task_gains or DEFAULT_TASK_GAINS[self.tasks]

    def preset_hosmo_L(self) -> float | None:
        """The HOSMO gain L printed beside the preset (None when it has none)."""
        if not self.preset:
            return None
        from controller import presets

        return presets.get(self.preset).hosmo_L

    def law_params(self) -> Any:
        """What to hand controller.laws.make: the preset with `gains` applied, or `gains` alone."""
        if not self.preset:
            return dict(self.gains)
        if not self.gains:
            return self.preset
        from controller import presets

        base = presets.get(self.preset)
        params = getattr(base, "params", base)
        names = {f.name for f in dataclasses.fields(params)}
        over = {}
        for k, v in self.gains.items():
            if k not in names:
                raise ConfigError(f"controller.gains.{k}", f"not a gain of {self.law}: {sorted(names)}")
            over[k] = tuple(v) if isinstance(v, list) else v
        return dataclasses.replace(params, **over)
