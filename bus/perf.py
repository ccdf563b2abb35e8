"""A node's counters (PX4-style perf counters, `Perf`) and its timeline trace (`Timeline`). Pure logic.

The trace is a diagnostic, off by default: with ``AIAUV_TRACE_DIR`` set in a node's environment, its runner
records one int64 row per tick of `TRACE_COLUMNS` and writes ``<dir>/<node>.npy`` when it closes. The stamps
are CLOCK_MONOTONIC, comparable across the processes of one machine, so the lockstep chain can be split
exactly (benchmarks/bench_lockstep.py does).
"""

from __future__ import annotations

import os
from array import array
from dataclasses import dataclass, field

import numpy as np

TRACE_ENV = "AIAUV_TRACE_DIR"
TRACE_COLUMNS = (
    "tick",
    "gates_met",
    "on_tick_start",
    "on_tick_end",
    "first_put_end",
    "puts_end",
    "after_end",
)
"""One row per tick of the timeline trace: the tick, then CLOCK_MONOTONIC ns when its gates were met (real
time: when it woke), when on_tick began and ended, when its first output and all of on_tick's outputs were
put, and when after_tick's were (= puts_end without after_tick)."""


@dataclass
class Perf:
    """Per-node counters. Compute is on_tick plus after_tick (``on_tick_ns`` the first alone). Deadline miss:
    real time, a tick's work ended after the next deadline; lockstep, a tick's compute took longer than the
    node's period (it would have missed in real time)."""

    ticks: int = 0
    deadline_misses: int = 0
    ticks_skipped: int = 0
    malformed: int = 0
    stale: int = 0
    sched_priority: int = 0  # SCHED_FIFO priority in effect, 0: ordinary scheduling
    last_compute_ns: int = 0
    compute_ns: array = field(default_factory=lambda: array("q"))  # on_tick + after_tick, per tick
    on_tick_ns: array = field(default_factory=lambda: array("q"))  # on_tick alone: the chain's share

    def summary(self) -> dict:
        c, o = (
            np.frombuffer(a, dtype=np.int64) if len(a) else np.zeros(1, np.int64)
            for a in (self.compute_ns, self.on_tick_ns)
        )
        return {
            "ticks": self.ticks,
            "compute_p50_ns": int(np.percentile(c, 50)),
            "compute_p99_ns": int(np.percentile(c, 99)),
            "compute_max_ns": int(c.max()),
            "on_tick_p50_ns": int(np.percentile(o, 50)),
            "on_tick_p99_ns": int(np.percentile(o, 99)),
            "deadline_misses": self.deadline_misses,
            "ticks_skipped": self.ticks_skipped,
            "malformed": self.malformed,
            "stale": self.stale,
            "sched_priority": self.sched_priority,
        }


class Timeline:
    """Rows of `TRACE_COLUMNS`, one per tick; `save(name)` writes ``<directory>/<name>.npy``. A Timeline
    without a directory records nothing (``enabled`` False)."""

    def __init__(self, directory: str | None = None):
        self.directory = directory or None
        self.rows = array("q")

    @classmethod
    def from_env(cls, env=None) -> Timeline:
        return cls((os.environ if env is None else env).get(TRACE_ENV))

    @property
    def enabled(self) -> bool:
        return self.directory is not None

    def add(self, *row: int) -> None:
        if len(row) != len(TRACE_COLUMNS):
            raise ValueError(f"a timeline row has {len(TRACE_COLUMNS)} values, got {len(row)}")
        self.rows.extend(row)

    def array(self) -> np.ndarray:
        return np.frombuffer(self.rows, dtype=np.int64).reshape(-1, len(TRACE_COLUMNS))

    def save(self, name: str) -> None:
        if self.directory is not None:
            np.save(os.path.join(self.directory, f"{name}.npy"), self.array())
