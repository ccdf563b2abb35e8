"""Lockstep real-time factor of the whole five-process rig on the 2020 inspection scenario, against two
baselines measured in the same run, and where each tick's wall time goes.

Measured: ``ops.launcher.run_scenario`` (what ``ops run`` does: plant, mocap bridge, controller, thruster
driver, recorder on Zenoh) of ``inspection_2020`` (lockstep, ideal, adaptive GSTA) for ``--duration`` s of sim
time, ``--rounds`` times (median). The real-time factor is sim time over wall time between the recorder's
receipt of the first and the last clock tick (start-up and shutdown excluded; what the recorder logged, so a
recorder that fell behind would lower it); the whole `ops run` wall time is reported beside it.

Baselines, same run, same machine:
- the rig itself without the nodes' CPU wake-up latency request (``bus.cpu_latency_us = -1``, one run):
  what the request is worth;
- the pipelined rig (``scenario.command_delay_ticks = 1``, one run): each command acts one tick later, so the
  plant's step runs beside the rest of the chain on the other core. A different loop (one tick of
  computation delay), not the bar's: it says what the sequential chain costs;
- the in-process transport (``ops.inproc.run``, no log): the same nodes in one process, no bus: the compute
  floor of the lockstep tick (benchmarks/bench_inproc.py sets it beside the bare plant + controller loop);
- the bus alone (``tests/toy_chain.py`` with the rig's topology: plant -> mocap -> controller -> driver ->
  plant, 4 sequential hops, trivial on_ticks, a recorder-like subscriber): the transport floor.

Breakdown per tick, from the runners' timeline traces (bus/perf.py, ``AIAUV_TRACE_DIR``; CLOCK_MONOTONIC
stamps of one machine): for each node on the chain, its on_tick, the put of its first output (the one the
next node waits for), and the hop from the end of the upstream node's put to the moment this node's gates were
met (Zenoh's transport plus the wake-up and decode on the receiving side); after_tick is the work each node
does off the chain once its output is on the wire.

Reproduce: .venv/bin/python benchmarks/bench_lockstep.py [--duration 60] [--rounds 3] [--no-doc]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
from benchout import row, save
from hoststeal import cpu_times, describe, steal_share

ROOT = Path(__file__).resolve().parents[1]
TOY_CHAIN = str(ROOT / "tests" / "toy_chain.py")  # the bus-only baseline chain
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

HEADING = "## Lockstep real-time factor"
SCENARIO = "inspection_2020"
BAR = 5.0
CHAIN = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")


def inproc_rtf(duration_s: float) -> float:
    """The in-process transport's real-time factor over its ticks (ops.inproc.run: no log, no bus)."""
    from ops import inproc

    res = inproc.run(SCENARIO, {"scenario.duration_s": duration_s})
    return duration_s / res.outcome.wall_time_s


def demo_per_tick(ticks: int) -> float:
    """Wall seconds per tick of the bus demo chain with the rig's topology (as benchmarks/bench_zenoh.py)."""
    from bus.lifecycle import Control, PassiveSubscriber
    from bus.session import env_for, launcher_configs

    run_id = f"bl-{uuid.uuid4().hex[:8]}"
    hub, node = launcher_configs()
    env = {**os.environ, **env_for(node)}
    names = ["plant", "mocap", "controller", "driver"]
    with Control(run_id, hub) as ctl:
        rec = PassiveSubscriber(ctl.session, run_id)
        procs = [
            subprocess.Popen(
                [sys.executable, TOY_CHAIN, r, "--run-id", run_id, "--ticks", str(ticks), "--with-mocap"],
                env=env,
                stdout=subprocess.DEVNULL,
            )
            for r in names
        ]
        ctl.wait_for(names, 60)
        n = 0
        ctl.start(names, delay_s=0.0)
        first = last = None
        while n < ticks:
            item = rec.get(10.0)
            if item is None:
                raise SystemExit("the demo chain stalled")
            if item[0].endswith("/clock"):
                first = item[2] if first is None else first
                last = item[2]
                n += 1
        for p in procs:
            p.wait(timeout=60)
        rec.close()
    return (last - first) * 1e-9 / (ticks - 1)


def rig(duration_s: float, out_dir: Path, **overrides) -> dict:
    """One traced `ops run`: its real-time factor and the chain's per-tick timeline."""
    from rig_helpers import launch, load

    from bus.node import TRACE_COLUMNS, TRACE_ENV

    trace_dir = out_dir / "trace"
    trace_dir.mkdir()
    os.environ[TRACE_ENV] = str(trace_dir)
    try:
        t0 = time.perf_counter()
        run = launch(load(SCENARIO, scenario__duration_s=duration_s, **overrides), out_dir)
        total_wall = time.perf_counter() - t0
    finally:
        del os.environ[TRACE_ENV]
    if not run.outcome.ok:
        raise SystemExit(f"the rig run failed: {run.explain()}")
    clock = [r.publish_ns for r in run.log.by_suffix["clock"]]  # receive instants
    ticks = len(clock)
    wall = (clock[-1] - clock[0]) * 1e-9
    sim = (ticks - 1) / run.resolved["rates"]["controller_hz"]
    col = {c: i for i, c in enumerate(TRACE_COLUMNS)}
    tr = {n: {int(row[0]): row for row in np.load(trace_dir / f"{n}.npy")} for n in CHAIN}
    common = sorted(set.intersection(*(set(t) for t in tr.values())))
    ks = [k for k in common[20:-5] if k + 1 in tr[CHAIN[0]]]  # steady state

    def seg(node, a, b, up=None, k_off=0):
        src = tr[up] if up else tr[node]
        return np.array([tr[node][k + k_off][col[b]] - src[k][col[a]] for k in ks]) * 1e-3  # us

    parts = {}
    for i, node in enumerate(CHAIN):
        up = CHAIN[i - 1]
        hop = (
            seg(node, "first_put_end", "gates_met", up=up, k_off=1)
            if i == 0
            else seg(node, "first_put_end", "gates_met", up=up)
        )
        parts[node] = {
            "hop": hop,
            "on_tick": seg(node, "on_tick_start", "on_tick_end"),
            "put": seg(node, "on_tick_end", "first_put_end"),
            "runner": seg(node, "gates_met", "on_tick_start"),
            "after": seg(node, "puts_end", "after_end"),
        }
    period = seg(CHAIN[0], "gates_met", "gates_met", up=CHAIN[0], k_off=1)
    return {
        "rtf": sim / wall,
        "per_tick": wall / (ticks - 1),
        "ticks": ticks,
        "total_wall": total_wall,
        "parts": parts,
        "period_us": period,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="sim time of each rig run [s]")
    ap.add_argument("--rounds", type=int, default=3, help="rig runs (the median one is reported)")
    ap.add_argument("--inproc-duration", type=float, default=20.0, help="sim time of the in-process run [s]")
    ap.add_argument("--demo-ticks", type=int, default=2000)
    ap.add_argument("--no-doc", action="store_true", help="print only, write no benchmarks/out file")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    t0 = cpu_times()
    off = inproc_rtf(args.inproc_duration)
    demo = demo_per_tick(args.demo_ticks)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            d = Path(tmp) / f"round{i}"
            d.mkdir()
            runs.append(rig(args.duration, d))
            print(f"round {i + 1}/{args.rounds}: {runs[-1]['rtf']:.2f}x real time", flush=True)
        d = Path(tmp) / "no_latency_request"
        d.mkdir()
        nolat = rig(args.duration, d, bus__cpu_latency_us=-1)
        print(f"without the CPU latency request: {nolat['rtf']:.2f}x real time", flush=True)
        d = Path(tmp) / "pipelined"
        d.mkdir()
        piped = rig(args.duration, d, scenario__command_delay_ticks=1)
        print(f"pipelined (command_delay_ticks = 1): {piped['rtf']:.2f}x real time", flush=True)
    steal = steal_share(t0, cpu_times())
    rtfs = sorted(r["rtf"] for r in runs)
    r = sorted(runs, key=lambda x: x["rtf"])[len(runs) // 2]
    cmd = (
        ".venv/bin/python benchmarks/bench_lockstep.py"
        + (f" --duration {args.duration:g}" if args.duration != 60.0 else "")
        + (f" --rounds {args.rounds}" if args.rounds != 3 else "")
    )
    rows = [
        f"| the same nodes in one process, no bus (`ops.inproc`, baseline) | {10.0 / off:.2f} | {off:.1f}x | "
        f"{r['rtf'] / off:.2f} |",
        f"| bus alone: toy chain, rig topology (baseline) | {demo * 1e3:.2f} | {0.01 / demo:.1f}x | "
        f"{r['rtf'] / (0.01 / demo):.2f} |",
        f"| the rig without its CPU wake-up latency request (`bus.cpu_latency_us = -1`), one run | "
        f"{nolat['per_tick'] * 1e3:.2f} | {nolat['rtf']:.1f}x | {r['rtf'] / nolat['rtf']:.2f} |",
        f"| the pipelined rig (`scenario.command_delay_ticks = 1`: one tick of command delay), one run | "
        f"{piped['per_tick'] * 1e3:.2f} | {piped['rtf']:.1f}x | {r['rtf'] / piped['rtf']:.2f} |",
        f"| **the rig: five processes (`ops run`), median of {len(runs)}** | **{r['per_tick'] * 1e3:.2f}** | "
        f"**{r['rtf']:.1f}x** | 1.00 |",
    ]
    seg_rows, total = [], 0.0
    for node in CHAIN:
        p = r["parts"][node]
        med = {k: float(np.median(v)) for k, v in p.items()}
        chain = med["hop"] + med["runner"] + med["on_tick"] + med["put"]
        total += chain
        seg_rows.append(
            f"| {node} | {med['hop']:.0f} | {med['runner']:.0f} | {med['on_tick']:.0f} | "
            f"{med['put']:.0f} | {chain:.0f} | {med['after']:.0f} |"
        )
    period = float(np.median(r["period_us"]))
    verdict = "meets" if r["rtf"] >= BAR else "misses"
    section = "\n".join(
        [
            HEADING,
            "",
            f"`{SCENARIO}` (2020 robot, ideal profile, adaptive GSTA with the EKF, 100 Hz ticks), "
            f"{args.duration:g} s of sim time ({r['ticks']} ticks) per run, {len(runs)} runs (real-time factors "
            f"{', '.join(f'{x:.2f}x' for x in rtfs)}; the median run is shown), each measured between the "
            f"recorder's receipt of the first and the last clock tick; 2 cores shared with the rest of the "
            f"team's work (load average {load:.1f} at the start; {describe(steal)} of the VM's CPU time over the "
            f"whole benchmark, /proc/stat). Baselines in the same run: the in-process "
            f"transport ({args.inproc_duration:g} s) and the bus demo chain ({args.demo_ticks} ticks). "
            f"Reproduce: `{cmd}`.",
            "",
            "| what | wall per tick [ms] | real-time factor | rig RTF / this |",
            "|---|---|---|---|",
            *rows,
            "",
            f"The bar is {BAR:g}x real time: the rig {verdict} it ({r['rtf']:.2f}x, median; the whole `ops run` "
            f"of that round, start-up and shutdown included, took {r['total_wall']:.1f} s of wall time for "
            f"{args.duration:g} s). The pipelined rig, a loop with one tick of command delay, ran at "
            f"{piped['rtf']:.2f}x.",
            "",
            "Where a tick goes (median run, p50 per segment in µs, from the runners' timeline traces): hop = end "
            "of the upstream node's first put to this node's gates met; runner = gates met to on_tick; put = the "
            "first output on the wire; after_tick runs off the chain.",
            "",
            "| node | hop | runner | on_tick | put | on the chain | after_tick (off it) |",
            "|---|---|---|---|---|---|---|",
            *seg_rows,
            f"| sum (p50s) | | | | | {total:.0f} | |",
            f"| the plant's tick period (p50) | | | | | {period:.0f} | |",
            "",
        ]
    )
    print(section)
    print(f"reproduce: {cmd}")
    if not args.no_doc:
        save(
            __file__,
            HEADING,
            section,
            [
                row(
                    f"lockstep rig, {SCENARIO}, median of {len(runs)}",
                    r["rtf"],
                    "x real time",
                    "offline loop, no bus",
                    off,
                    f"≥ {BAR:g}x real time",
                    cmd,
                ),
                row(
                    "lockstep rig, pipelined (command_delay_ticks = 1)",
                    piped["rtf"],
                    "x real time",
                    "the sequential rig (median run)",
                    r["rtf"],
                    "",
                    cmd,
                ),
            ],
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
