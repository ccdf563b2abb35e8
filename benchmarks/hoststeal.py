"""How much CPU time the hypervisor took from this VM during a measurement: the `steal` column of /proc/stat's
aggregate ``cpu`` line (time a vCPU was runnable but the host ran something else). These 2-vCPU machines share
their host; a benchmark run during heavy steal is a measurement of the host, and says so beside its figures.

    before = cpu_times(); ...; share = steal_share(before, cpu_times())   # 0.0-1.0, or None without /proc
"""

from __future__ import annotations

from pathlib import Path

STAT = Path("/proc/stat")


def cpu_times() -> list[int] | None:
    """The aggregate cpu line's counters (user, nice, system, idle, iowait, irq, softirq, steal, ...)."""
    try:
        first = STAT.read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    return [int(x) for x in first[1:]] if first and first[0] == "cpu" else None


def steal_share(before: list[int] | None, after: list[int] | None) -> float | None:
    """Steal over all CPU time between the two readings (guest columns are inside user, so not added)."""
    if not before or not after or len(before) < 8 or len(after) < 8:
        return None
    d = [a - b for a, b in zip(after[:8], before[:8], strict=True)]
    total = sum(d)
    return d[7] / total if total > 0 else None


def describe(share: float | None) -> str:
    return "host steal: not measured (no /proc/stat)" if share is None else f"host steal {100 * share:.1f} %"
