"""Lockstep throughput of the real plant, mocap bridge and thruster driver processes, against the bus's toy
chain measured in the same run.

Baseline: ``python -m bus.demo`` plant -> controller -> driver (three processes, trivial on_ticks).
Measured: ``python -m plant_emulator``, ``python -m mocap_bridge``, ``python -m thruster_driver`` with this
script as the controller (it answers robot/sensors + mocap/pose of tick k with a zero controller/desired k),
2020 robot, lab profiles. Reports wall time per tick, the real-time factor at 100 Hz, the ratio to the
baseline, and each node's compute time per tick (the runner's perf counters), and writes them to
docs/benchmarks.md under "Sensing and actuation chain".

Reproduce: /work/venv/bin/python benchmarks/bench_sensing_chain.py [--ticks 500]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from docsection import write_section  # noqa: E402

from bus import keys  # noqa: E402
from bus.codec import decode  # noqa: E402
from bus.lifecycle import Control, Outlet, PassiveSubscriber  # noqa: E402
from bus.messages import Desired, OpsEvent  # noqa: E402
from bus.session import env_for, launcher_configs  # noqa: E402

NODES = ["plant_emulator", "mocap_bridge", "thruster_driver"]
HEADING = "## Sensing and actuation chain"


def run_baseline(ticks: int) -> float:
    run_id = f"b-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    env = {**os.environ, **env_for(node_cfg)}
    with Control(run_id, hub) as ctl:
        procs = [subprocess.Popen([sys.executable, "-m", "bus.demo", role, "--run-id", run_id, "--ticks",
                                   str(ticks)], env=env, stdout=subprocess.DEVNULL)
                 for role in ("plant", "controller", "driver")]
        ctl.wait_for(["plant", "controller", "driver"], timeout_s=30)
        t0 = time.perf_counter()
        ctl.start(["plant", "controller", "driver"])
        for p in procs:
            p.wait(timeout=120)
        return (time.perf_counter() - t0) / ticks


def run_chain(ticks: int, tmp: Path) -> tuple[float, dict]:
    sc = {"scenario": {"name": "bench", "mode": "lockstep", "duration_s": (ticks - 1) / 100.0, "seed": 1},
          "vehicle": {"model": "eelume_2020", "base_link": 5},
          "rates": {"controller_hz": 100.0, "sensors_hz": 100.0, "truth_hz": 100.0, "mocap_hz": 100.0},
          "plant": {"profile": "lab"}, "mocap": {"profile": "lab"}, "driver": {"armed_on_start": True},
          "reference": {"shape": "c_shape"}}
    path = tmp / "scenario.json"
    path.write_text(json.dumps(sc))
    run_id = f"b-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    env = {**os.environ, **env_for(node_cfg)}
    prefix = keys.run_prefix(run_id) + "/"
    perf: dict[str, dict] = {}
    with Control(run_id, hub) as ctl:
        out = Outlet(ctl.session, run_id, "controller", ["controller/desired"])
        sub = PassiveSubscriber(ctl.session, run_id)
        procs = [subprocess.Popen([sys.executable, "-m", n, "--scenario", str(path), "--run-id", run_id],
                                  env=env, stdout=subprocess.DEVNULL) for n in NODES]
        ctl.wait_for(NODES, timeout_s=60)
        seen: dict[str, int] = {"robot/sensors": -1, "mocap/pose": -1}
        t0 = time.perf_counter()
        ctl.start(NODES)
        k = 0
        while k < ticks:
            item = sub.get(5.0)
            if item is None:
                raise SystemExit(f"chain stalled at tick {k}")
            key, payload, _ = item
            suffix = key[len(prefix):]
            if suffix in seen:
                seen[suffix] = max(seen[suffix], json.loads(payload)["tick"])
            elif suffix == "ops/events":
                ev = decode(OpsEvent, payload, key)
                if ev.kind == "info" and ev.text.startswith("{"):
                    perf[ev.node] = json.loads(ev.text)
            while min(seen.values()) >= k and k < ticks:
                out.publish("controller/desired", Desired(tick=k, thrust=[0.0] * 12, joint_torque=[0.0] * 8,
                                                          joint_reference=[0.0] * 8), k * 10_000_000)
                k += 1
        for p in procs:
            p.wait(timeout=60)
        wall = (time.perf_counter() - t0) / ticks
        end = time.monotonic() + 1.0
        while len(perf) < len(NODES) and time.monotonic() < end:
            item = sub.get(0.1)
            if item and item[0].endswith("ops/events"):
                ev = decode(OpsEvent, item[1], item[0])
                if ev.kind == "info" and ev.text.startswith("{"):
                    perf[ev.node] = json.loads(ev.text)
        sub.close()
        out.close()
    return wall, perf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=500)
    ap.add_argument("--no-doc", action="store_true")
    args = ap.parse_args()
    base = run_baseline(args.ticks)
    with tempfile.TemporaryDirectory() as tmp:
        wall, perf = run_chain(args.ticks, Path(tmp))
    cmd = "/work/venv/bin/python benchmarks/bench_sensing_chain.py" + (
        f" --ticks {args.ticks}" if args.ticks != 500 else "")
    rows = [f"| `bus.demo` toy chain (baseline) | {base * 1e3:.2f} | {0.01 / base:.1f}x | 1.00 |",
            f"| plant + mocap bridge + driver (+ this script as controller) | {wall * 1e3:.2f} | "
            f"{0.01 / wall:.1f}x | {wall / base:.2f} |"]
    comp = [f"| {n} | {perf[n]['compute_p50_ns'] / 1e3:.0f} | {perf[n]['compute_p99_ns'] / 1e3:.0f} |"
            for n in NODES if n in perf]
    section = "\n".join([
        HEADING, "",
        f"Lockstep, {args.ticks} ticks at 100 Hz, 2020 robot, lab profiles (plant RK4 at its default step), "
        "2 cores shared with the rest of the team's work. Reproduce: `" + cmd + "`.", "",
        "| chain | wall per tick [ms] | real-time factor | / baseline |", "|---|---|---|---|", *rows, "",
        "Compute per tick inside on_tick (the runner's perf counters):", "",
        "| node | p50 [µs] | p99 [µs] |", "|---|---|---|", *comp, ""])
    print(section)
    print(f"reproduce: {cmd}")
    if not args.no_doc:
        write_section(HEADING, section)


if __name__ == "__main__":
    main()
