"""DriverConfig: the scenario's `[driver]` section (thesis 2.4.2).

`f_max_n` and `torque_limit_nm` left unset take the vehicle description's values (the thruster table's
maximum thrust, ≈ 60 N for 2020 and ≈ 50 N for 2016; the joint torque limit, 16 Nm for 2020).
`armed_on_start`: the driver's state before any "arm"/"disarm" event on `ops/events` (the launcher arms).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bus.config import ConfigError, field, from_mapping, to_mapping


@dataclass(frozen=True)
class DriverConfig:
    rate_hz: float = field(100.0, min=1e-3, doc="real-time rate; in lockstep the driver runs every tick")
    watchdog_timeout_s: float = field(0.1, min=1e-6, max=60.0, doc="desired older than this → zero thrust")
    f_max_n: float | None = field(None, min=1e-3, doc="force at command 100 (linear map); unset: vehicle's")
    torque_limit_nm: float | None = field(None, min=1e-3, doc="joint torque clamp; unset: vehicle's")
    armed_on_start: bool = field(False, doc="armed before any arm/disarm event")
    latch_watchdog: bool = field(
        True, doc="real time: a watchdog trip disarms until the operator re-arms (lockstep never latches)"
    )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], prefix: str = "driver") -> DriverConfig:
        """Build from a `[driver]` section; unknown keys and bad values raise ConfigError naming the key."""
        if not isinstance(data, Mapping):
            raise ConfigError(prefix, f"expected a table, got {data!r}")
        return from_mapping(cls, data, prefix)

    from_dict = from_mapping

    def to_mapping(self) -> dict[str, Any]:
        return to_mapping(self)
