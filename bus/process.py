"""The `python -m <package>` entry point shared by the rig's processes.

Each process package has a `build(scenario) -> (node, runner kwargs)` (the kwargs include ``mode``) and a
`report(node, runner) -> dict` of its own counters; `main` does the rest: ``--scenario RESOLVED.json --run-id
ID`` on the command line, read the resolved scenario (a clear exit naming the file when it is unreadable), run
the node on a `bus.node.Runner`, print one JSON line (node, exit code, ticks, the report) and return the
runner's exit code.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path


def load_scenario(path: str | Path, name: str) -> dict:
    """The resolved scenario (JSON) that `ops run` wrote; SystemExit naming the file if it is unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SystemExit(f"{name}: cannot read the resolved scenario {path}: {exc}") from exc


def every(tick_hz: float, rate_hz: float, key: str) -> int:
    """Ticks between two samples of an input at `rate_hz` on a `tick_hz` lockstep tick; ValueError naming
    ``rates.<key>`` unless the rate divides the tick rate."""
    n = tick_hz / rate_hz
    if rate_hz > tick_hz or abs(n - round(n)) > 1e-9:
        raise ValueError(f"rates.{key}: {rate_hz:g} Hz must divide the tick rate {tick_hz:g} Hz")
    return round(n)


def in_window(t: float, at_s: float, duration_s: float) -> bool:
    """Whether sim time t [s] lies in a fault's window [at_s, at_s + duration_s) (duration 0: from at_s to the
    end), with 1e-12 s of slack so that tick times k * period computed in floating point fall on the side
    of a boundary they are meant to (0.05 + 0.1 is 0.15000000000000002: the tick at 0.15 is outside)."""
    return at_s <= t + 1e-12 and (duration_s <= 0.0 or t + 1e-12 < at_s + duration_s)


def main(name: str, description: str, build: Callable, report: Callable, argv=None) -> int:
    ap = argparse.ArgumentParser(prog=f"python -m {name}", description=description)
    ap.add_argument("--scenario", required=True, help="the resolved scenario (JSON) of the run")
    ap.add_argument("--run-id", required=True)
    args = ap.parse_args(argv)
    from bus.node import Runner

    node, kwargs = build(load_scenario(args.scenario, name))
    runner = Runner(node, args.run_id, kwargs.pop("mode"), **kwargs)
    from bus.session import env_report

    note = env_report(load_scenario(args.scenario, name).get("bus"))
    if note:
        runner.notes.append(note)
    code = runner.run()
    print(
        json.dumps({"node": name, "code": code, "ticks": runner.perf.ticks, **report(node, runner)}),
        flush=True,
    )
    return code
