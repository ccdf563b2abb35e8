"""MocapConfig: the scenario's `[mocap]` section (thesis 2.3.2, 2.4.2).

Every number is a parameter. The defaults are the `lab` profile, our reconstruction of the Qualisys set-up:
100 Hz, 20 ms latency (Qualisys' own ≈ 6 ms at 160 Hz plus the UDP/LabVIEW hops) with up to 3 ms jitter,
1 mm / 0.2° noise, rare bursty dropouts, rare 5 cm outliers, the 10 m × 5.45 m × 1.35 m tracked volume
(thesis 2.3.2: "10 m × 1.35 m × 5.45 m", i.e. length × height × width) in the 40 m × 6.45 m × 1.5 m tank.
The `ideal` profile is perfect and instantaneous (the thesis's simulations). A mapping may name the profile
(``profile = "ideal"``) and override any field on top of it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bus.config import ConfigError, field, from_mapping, to_mapping

PROFILES = ("ideal", "lab")

_IDEAL = {
    "latency_s": 0.0,
    "jitter_s": 0.0,
    "noise_position_m": 0.0,
    "noise_orientation_deg": 0.0,
    "dropout_p_enter": 0.0,
    "outlier_p": 0.0,
}


@dataclass(frozen=True)
class MocapConfig:
    """Qualisys-like measurement model parameters (lab profile by default)."""

    rate_hz: float = field(100.0, min=1e-3, doc="frame rate; in lockstep it must divide the tick rate")
    latency_s: float = field(0.02, min=0.0, max=10.0, doc="fixed delay from exposure to delivery")
    jitter_s: float = field(
        0.003, min=0.0, doc="extra delay, uniform in [0, jitter_s]; must be below one frame period"
    )
    noise_position_m: float = field(0.001, min=0.0, doc="std of the Gaussian noise per axis")
    noise_orientation_deg: float = field(0.2, min=0.0, max=90.0, doc="std per axis of the rotation vector")
    dropout_p_enter: float = field(0.002, min=0.0, max=1.0, doc="per frame: good -> lost (Gilbert-Elliott)")
    dropout_p_exit: float = field(0.25, min=1e-9, max=1.0, doc="per frame: lost -> good; burst = 1/p")
    outlier_p: float = field(0.001, min=0.0, max=1.0, doc="per delivered frame: position jumps")
    outlier_m: float = field(0.05, min=0.0, max=10.0, doc="size of an outlier's position error")
    volume_center_m: tuple[float, float, float] = field(
        (0.0, 0.0, -0.75), doc="centre of the tracked box, inertial frame (z up, surface z = 0)"
    )
    volume_size_m: tuple[float, float, float] = field(
        (10.0, 5.45, 1.35), doc="extent of the tracked box along x, y, z"
    )
    surface_z_m: float = field(0.0, doc="frames are lost while any link centre is above this height")

    def __post_init__(self):
        period = 1.0 / self.rate_hz
        if self.jitter_s >= period:
            raise ConfigError(
                "mocap.jitter_s", f"must be below one frame period ({period:g} s), got {self.jitter_s!r}"
            )
        for i, size in enumerate(self.volume_size_m):
            if not (math.isfinite(size) and size > 0.0):
                raise ConfigError(f"mocap.volume_size_m[{i}]", f"must be > 0, got {size!r}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @classmethod
    def profile(cls, name: str = "lab", **overrides) -> MocapConfig:
        """The named profile ("ideal" | "lab") with field overrides."""
        return cls.from_mapping({"profile": name, **overrides})

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "mocap") -> MocapConfig:
        """Build from a `[mocap]` section; unknown keys and bad values raise ConfigError naming the key."""
        if not isinstance(data, Mapping):
            raise ConfigError(prefix, f"expected a table, got {data!r}")
        data = dict(data)
        name = data.pop("profile", "lab")
        if name not in PROFILES:
            raise ConfigError(f"{prefix}.profile", f"must be one of {list(PROFILES)}, got {name!r}")
        base = dict(_IDEAL) if name == "ideal" else {}
        return from_mapping(cls, {**base, **data}, prefix)

    from_dict = from_mapping

    def to_mapping(self) -> dict[str, Any]:
        return to_mapping(self)
