"""Lockstep real-time factor of the whole five-process rig on the 2020 inspection scenario, against two
baselines measured in the same run, and where each tick's wall time goes.

Measured: ``ops.launcher.run_scenario`` (what ``ops run`` does: plant, mocap bridge, controller, thruster
driver, recorder on Zenoh) of ``inspection_2020`` (lockstep, ideal, adaptive GSTA) for ``--duration`` s of sim
time. The real-time factor is sim time over wall time between the recorder's receipt of the first and the
last clock tick (start-up and shutdown excluded; the whole `ops run` wall time is reported beside it).

Baselines, same run, same machine:
- the offline loop (``controller.offline.run_offline``): the same plant and controller logic in one process,
  no bus: the compute floor of the lockstep tick;
- the bus alone (``python -m bus.demo`` with the rig's topology: plant -> mocap -> controller -> driver ->
  plant, 4 sequential hops, trivial on_ticks, a recorder-like subscriber): the transport floor.

Breakdown per tick: each node's segment of the lockstep chain from the recorder's receive times (command k ->
truth k+1 is the plant's, truth k -> mocap k the bridge's, mocap k -> desired k the controller's, desired k ->
command k the driver's: each is one hop plus that node's runner work), against that node's on_tick compute
(the runner's perf counters).

Reproduce: /work/venv/bin/python benchmarks/bench_lockstep.py [--duration 60] [--no-doc]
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
from docsection import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

HEADING = "## Lockstep real-time factor"
SCENARIO = "inspection_2020"
BAR = 5.0
SEGMENTS = (  # (node, from topic at tick k + offset, to topic at tick k)
    ("plant_emulator", "driver/command", -1, "plant/truth"),
    ("mocap_bridge", "plant/truth", 0, "mocap/pose"),
    ("controller", "mocap/pose", 0, "controller/desired"),
    ("thruster_driver", "controller/desired", 0, "driver/command"),
)


def offline_rtf(duration_s: float) -> float:
    import vehicle
    from controller.config import ControllerConfig
    from controller.offline import run_offline
    from controller.references import Schedule
    from ops import scenario
    from plant_emulator import PlantConfig

    sc = scenario.load(SCENARIO, {"scenario.duration_s": duration_s}).resolved()
    veh = sc["vehicle"]
    t0 = time.perf_counter()
    run_offline(vehicle.by_name(veh["model"], veh["base_link"]), PlantConfig.from_mapping(sc["plant"]),
                ControllerConfig.from_mapping(sc["controller"]), Schedule.from_mapping(sc["reference"]),
                duration_s, control_hz=sc["rates"]["controller_hz"])
    return duration_s / (time.perf_counter() - t0)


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
        procs = [subprocess.Popen([sys.executable, "-m", "bus.demo", r, "--run-id", run_id, "--ticks",
                                   str(ticks), "--with-mocap"], env=env, stdout=subprocess.DEVNULL)
                 for r in names]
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


def rig(duration_s: float, out_dir: Path):
    from rig_helpers import launch, load

    t0 = time.perf_counter()
    run = launch(load(SCENARIO, scenario__duration_s=duration_s), out_dir)
    total_wall = time.perf_counter() - t0
    if not run.outcome.ok:
        raise SystemExit(f"the rig run failed: {run.explain()}")
    log = run.log
    recv = {s: {m.tick: r.log_ns for m, r in zip(log.decoded(s), log.by_suffix[s], strict=True)}
            for s in ("clock", "plant/truth", "mocap/pose", "controller/desired", "driver/command")}
    clock = recv["clock"]
    ticks = sorted(clock)
    wall = (clock[ticks[-1]] - clock[ticks[0]]) * 1e-9
    per_tick = wall / (len(ticks) - 1)
    segments = {}
    for node, src, off, dst in SEGMENTS:
        d = [recv[dst][k] - recv[src][k + off] for k in ticks[1:] if k + off in recv[src] and k in recv[dst]]
        segments[node] = np.array(d) * 1e-3  # us
    perf = {n: log.perf(n) for n, *_ in SEGMENTS}
    sim = (ticks[-1] - ticks[0]) / run.resolved["rates"]["controller_hz"]
    return {"rtf": sim / wall, "per_tick": per_tick, "segments": segments, "perf": perf,
            "total_wall": total_wall, "ticks": len(ticks)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="sim time of the rig run [s]")
    ap.add_argument("--offline-duration", type=float, default=20.0, help="sim time of the offline loop [s]")
    ap.add_argument("--demo-ticks", type=int, default=2000)
    ap.add_argument("--no-doc", action="store_true", help="print only, leave docs/benchmarks.md alone")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    off = offline_rtf(args.offline_duration)
    demo = demo_per_tick(args.demo_ticks)
    with tempfile.TemporaryDirectory() as tmp:
        r = rig(args.duration, Path(tmp))
    cmd = "/work/venv/bin/python benchmarks/bench_lockstep.py" + (
        f" --duration {args.duration:g}" if args.duration != 60.0 else "")
    rows = [
        f"| offline loop, one process, no bus (baseline) | {10.0 / off:.2f} | {off:.1f}x | "
        f"{r['rtf'] / off:.2f} |",
        f"| bus alone: `bus.demo`, rig topology (baseline) | {demo * 1e3:.2f} | {0.01 / demo:.1f}x | "
        f"{r['rtf'] / (0.01 / demo):.2f} |",
        f"| **the rig: five processes (`ops run`)** | **{r['per_tick'] * 1e3:.2f}** | **{r['rtf']:.1f}x** | "
        f"1.00 |",
    ]
    seg_rows = []
    for node, *_ in SEGMENTS:
        seg = r["segments"][node]
        comp = r["perf"][node]["compute_p50_ns"] / 1e3 if r["perf"][node] else float("nan")
        p50 = float(np.percentile(seg, 50))
        p99 = float(np.percentile(seg, 99))
        seg_rows.append(f"| {node} | {p50:.0f} | {p99:.0f} | {comp:.0f} | {p50 - comp:.0f} |")
    seg_sum = sum(float(np.percentile(r["segments"][n], 50)) for n, *_ in SEGMENTS)
    verdict = "meets" if r["rtf"] >= BAR else "misses"
    floor_ms = 10.0 / off + demo * 1e3
    section = "\n".join([
        HEADING, "",
        f"`{SCENARIO}` (2020 robot, ideal profile, adaptive GSTA with the EKF, 100 Hz ticks), "
        f"{args.duration:g} s of sim time ({r['ticks']} ticks), measured between the recorder's receipt of "
        f"the first and the last clock tick; 2 cores shared with the rest of the team's work (load average "
        f"{load:.1f} at the start). Baselines in the same run: the offline loop "
        f"({args.offline_duration:g} s) and the bus demo chain ({args.demo_ticks} ticks). "
        f"Reproduce: `{cmd}`.", "",
        "| what | wall per tick [ms] | real-time factor | rig RTF / this |", "|---|---|---|---|", *rows, "",
        f"The bar is {BAR:g}x real time: the rig {verdict} it ({r['rtf']:.1f}x; the whole `ops run`, "
        f"start-up and shutdown included, took {r['total_wall']:.1f} s of wall time for "
        f"{args.duration:g} s). The two floors measured beside it add up to {floor_ms:.2f} ms per tick "
        f"(compute {10.0 / off:.2f} + bus {demo * 1e3:.2f}) against the {10.0 / BAR:.1f} ms per tick of "
        f"{BAR:g}x; the rest ({r['per_tick'] * 1e3 - floor_ms:.2f} ms) is the five processes, the recorder "
        f"and the launcher competing for the 2 cores.",
        "",
        "Where a tick goes (the lockstep chain's segments from the recorder's receive times; each is one hop "
        "plus the node's runner work; compute is on_tick alone):", "",
        "| segment (node) | p50 [µs] | p99 [µs] | on_tick p50 [µs] | hop + runner p50 [µs] |",
        "|---|---|---|---|---|", *seg_rows,
        f"| sum of p50 | {seg_sum:.0f} | | | |", ""])
    print(section)
    print(f"reproduce: {cmd}")
    if not args.no_doc:
        write_section(HEADING, section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
