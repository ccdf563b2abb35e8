"""The driver's command watchdog (pure logic): stale desired commands → zero thrust.

Given the age of the latest good desired command and a timeout, `Watchdog.check` says whether thrust must be
zeroed. It starts tripped (nothing received yet), trips when the age exceeds the timeout, and re-arms as
soon as a fresh command returns. `event` says what changed on the last check: "tripped", "rearmed" or "".
"""

from __future__ import annotations

import math

TOLERANCE_S = 1e-9
"""Ages within 1 ns of the timeout count as fresh (tick times are sums of float periods)."""


class Watchdog:
    """Trip on stale commands, re-arm on fresh ones. Ages in seconds (sim or wall time, caller's choice)."""

    def __init__(self, timeout_s: float):
        if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"watchdog timeout_s: expected a finite value > 0, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.reset()

    def reset(self) -> None:
        self.tripped = True  # nothing received yet
        self.trips = 0  # fresh → stale transitions
        self.event = ""

    def check(self, age_s: float | None) -> bool:
        """True when the output must be zeroed. age_s None means no command has ever been received."""
        if age_s is not None and not math.isfinite(age_s):
            raise ValueError(f"watchdog age_s: non-finite {age_s!r}")
        stale = age_s is None or age_s > self.timeout_s + TOLERANCE_S
        self.event = ""
        if stale and not self.tripped:
            self.trips += 1
            self.event = "tripped"
        elif not stale and self.tripped and age_s is not None:
            self.event = "rearmed"
        self.tripped = stale
        return stale
