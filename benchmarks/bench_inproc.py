"""Speed of the in-process lockstep transport (`ops.inproc`) against the bare plant + controller loop and the
Zenoh rig, interleaved in one run.

Measured, each round in turn, on ``inspection_2020`` (2020 robot, ideal profile, adaptive GSTA with the EKF,
100 Hz ticks) for ``--duration`` s of sim time:
- the bare loop: ``Plant.step`` and ``controller.core.Controller.tick`` in a plain Python loop (the measured
  state as the measurement, the driver's linear map, no nodes, no messages, no log): the compute floor;
- the study loop: ``ops.inproc.run`` (the four nodes in this process, no log);
- the in-process transport with the recorder: the same, with ``ops.recorder.McapLog`` writing run.mcap (what
  ``ops run --transport inproc`` runs);
- the Zenoh rig: ``ops.launcher.run_scenario`` (five processes on Zenoh; its factor is sim time over the wall
  time between the recorder's log times of the first and the last clock tick, as bench_lockstep.py).
The in-process loops and the bare loop are measured over their ticks, in wall time (real-time factor) and in
this process's CPU time per tick. The bar (in-process >= 0.9 x the bare loop) is judged on CPU time: on a
shared 2-core host the wall-time factor of a one-process loop measures its share of the CPU as much as its
speed (the Zenoh rig, on two cores, gets more of it), and CPU time does not. Per-round ratios, then medians.

Writes benchmarks/out/bench_inproc.json: {figure, baseline, ratio, bar, command, ...}.
Reproduce: .venv/bin/python benchmarks/bench_inproc.py [--duration 10] [--rounds 3] [--no-zenoh]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENARIO = "inspection_2020"
BAR = 0.9


def bare_rtf(duration_s: float) -> tuple[float, float]:
    """Plant.step + Controller.tick in a plain loop over the scenario's ticks: (sim s per wall s, CPU s per
    tick)."""
    import vehicle
    from bus.clock import period_s
    from controller.allocation import thrust_to_command
    from controller.config import ControllerConfig
    from controller.core import Controller, Measurements
    from controller.references import Schedule
    from ops import scenario
    from plant_emulator import Plant, PlantConfig
    from plant_emulator.node import initial_state

    sc = scenario.load(SCENARIO, {"scenario.duration_s": duration_s}).resolved()
    veh = sc["vehicle"]
    desc = vehicle.by_name(veh["model"], veh["base_link"])
    plant = Plant(desc, PlantConfig.from_mapping(sc["plant"]))
    plant.reset(**initial_state(sc, desc.n_joints), t=0.0)
    ctrl = Controller(
        desc, ControllerConfig.from_mapping(sc["controller"]), Schedule.from_mapping(sc["reference"])
    )
    s = plant.state
    ctrl.reset(np.concatenate([s.position, s.quaternion, s.q]), None, 0.0)
    hz = sc["rates"]["controller_hz"]
    dt = period_s(hz)
    ticks = round(duration_s * hz) + 1
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(ticks):
        s = plant.state
        out = ctrl.tick(k * dt, dt, Measurements(quaternion=s.quaternion, q=s.q, position=s.position))
        plant.step(thrust_to_command(out.thrust, ctrl.f_max), out.joint_torque, dt)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return (ticks - 1) * dt / wall, cpu / ticks


def study_rtf(duration_s: float, out_dir: Path | None = None) -> tuple[float, float]:
    """The in-process loop: (RTF over its ticks, CPU s per tick). Without `out_dir`, ``ops.inproc.run`` (the
    study loop, no log); with it, the transport as ``ops run --transport inproc`` runs it: the same rig with
    the recorder's McapLog writing run.mcap (``ops.inproc.build`` + ``loop`` + ``finish``)."""
    from ops import inproc, scenario

    if out_dir is None:
        res = inproc.run(SCENARIO, {"scenario.duration_s": duration_s})
        ticks = len(res.t)
        return (ticks - 1) * 0.01 / res.outcome.wall_time_s, res.cpu_s / ticks
    sc = scenario.load(SCENARIO, {"scenario.duration_s": duration_s})
    run_id = f"bench-{len(list(out_dir.iterdir()))}"
    log = inproc.recorder(out_dir / run_id, run_id, sc.resolved())
    rig = inproc.build(sc.resolved(), run_id, log)
    result = inproc.loop(rig)
    inproc.finish(rig, result)
    log.finish()
    if not result.outcome.ok:
        raise SystemExit(f"the in-process run failed: {result.outcome.reason}")
    return (rig.ticks - 1) * rig.period_s / result.wall_s, result.cpu_s / rig.ticks


def transport_rtf(duration_s: float, out_dir: Path, transport: str) -> float:
    """One `run_scenario`; sim time over the wall time between the first and last clock tick's log time."""
    from ops import launcher, scenario
    from ops.recorder import read_messages

    sc = scenario.load(SCENARIO, {"scenario.duration_s": duration_s, "scenario.transport": transport})
    outcome, run_dir = launcher.run_scenario(sc, out_dir, progress=False)
    if not outcome.ok:
        if transport == "inproc":
            raise SystemExit(f"{transport} run failed: {outcome.reason}")
        print(f"  the {transport} run failed ({outcome.reason}): left out", flush=True)
        return float("nan")
    clock = [m.log_ns for m in read_messages(run_dir / launcher.MCAP_NAME) if m.topic.endswith("clock")]
    return (len(clock) - 1) / sc.rates.controller_hz / ((clock[-1] - clock[0]) * 1e-9)


NAMES = {
    "bare": "bare loop: Plant.step + Controller.tick (baseline)",
    "study": "in-process, no log (ops.inproc.run, the study loop)",
    "inproc": "in-process transport with the recorder (run.mcap)",
    "zenoh": "Zenoh rig: five processes (ops run)",
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="sim time of each run [s]")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-zenoh", action="store_true", help="skip the Zenoh rig")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    rows: dict[str, list[float]] = {k: [] for k in NAMES}
    cpu: dict[str, list[float]] = {"bare": [], "study": [], "inproc": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            rtf, c = bare_rtf(args.duration)
            rows["bare"].append(rtf)
            cpu["bare"].append(c)
            rtf, c = study_rtf(args.duration)
            rows["study"].append(rtf)
            cpu["study"].append(c)
            rtf, c = study_rtf(args.duration, Path(tmp))
            rows["inproc"].append(rtf)
            cpu["inproc"].append(c)
            if not args.no_zenoh:
                rows["zenoh"].append(transport_rtf(args.duration, Path(tmp), "zenoh"))
            done = ", ".join(f"{k} {v[-1]:.2f}x" for k, v in rows.items() if v)
            print(f"round {i + 1}/{args.rounds}: {done}", flush=True)
    med = {k: statistics.median(x for x in v if x == x) for k, v in rows.items() if any(x == x for x in v)}
    cpu_us = {k: statistics.median(v) * 1e6 for k, v in cpu.items()}
    # same round, interleaved: per-round ratios, then their median
    wall_ratio = {
        k: statistics.median(a / b for a, b in zip(rows[k], rows["bare"], strict=True))
        for k in ("study", "inproc")
    }
    cpu_ratio = {
        k: statistics.median(b / a for a, b in zip(cpu[k], cpu["bare"], strict=True))
        for k in ("study", "inproc")
    }
    ratio = cpu_ratio["inproc"]
    cmd = "python benchmarks/bench_inproc.py"
    cmd += f" --duration {args.duration:g}" if args.duration != 10 else ""
    cmd += (f" --rounds {args.rounds}" if args.rounds != 3 else "") + (" --no-zenoh" if args.no_zenoh else "")
    print(
        f"\n{SCENARIO}, {args.duration:g} s of sim time per run, {args.rounds} interleaved rounds "
        f"(load average {load:.1f} at the start); medians:\n"
    )
    print(f"| {'what':<62} | {'RTF':>7} | {'CPU us/tick':>11} | {'bare / this (CPU)':>17} |")
    print(f"|{'-' * 64}|{'-' * 9}|{'-' * 13}|{'-' * 19}|")
    for k, v in med.items():
        c = f"{cpu_us[k]:11.0f}" if k in cpu_us else f"{'':11}"
        r = f"{cpu_ratio[k]:17.3f}" if k in cpu_ratio else f"{'':17}"
        print(f"| {NAMES[k]:<62} | {v:6.2f}x | {c} | {r} |")
    verdict = "meets" if ratio >= BAR else "misses"
    print(
        f"\nin-process transport / bare loop: {ratio:.3f} in CPU time per tick (its real-time factor "
        f"over the bare loop's: {wall_ratio['inproc']:.3f}, per-round medians); bar {BAR:g}: {verdict}"
    )
    print(
        f"without the log (the study loop): {cpu_ratio['study']:.3f} in CPU time "
        f"({wall_ratio['study']:.3f} in real-time factor)"
    )
    print(f"reproduce: {cmd}")
    out = {
        "figure": cpu_us["inproc"],
        "baseline": cpu_us["bare"],
        "ratio": ratio,
        "bar": BAR,
        "command": cmd,
        "unit": "CPU us per tick (ratio = bare / in-process: the in-process speed in bare-loop units)",
        "scenario": SCENARIO,
        "duration_s": args.duration,
        "rtf": med,
        "rtf_rounds": rows,
        "cpu_us_per_tick": cpu_us,
        "cpu_rounds": cpu,
        "rtf_ratio": wall_ratio,
        "cpu_ratio": cpu_ratio,
        "inproc_over_zenoh_rtf": med["inproc"] / med["zenoh"] if "zenoh" in med else None,
        "load": load,
    }
    (ROOT / "benchmarks" / "out").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "out" / "bench_inproc.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
