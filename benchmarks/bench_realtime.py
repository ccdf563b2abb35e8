"""Real time at 100 Hz: the controller's tick jitter and deadline-miss ratio in the whole five-process rig,
against the same figures of the bus's toy chain measured in the same run.

Measured: ``ops.launcher.run_scenario`` of ``inspection_2020_lab`` (real time, lab profiles, adaptive GSTA
with the EKF) for ``--duration`` s (the doc figure: 300 s). From the MCAP log:
- tick jitter: per controller tick, |(stamp_k - stamp_j) - (k - j) T| with j the previous tick published and
  T = 10 ms; the stamps are ``controller/desired``'s header stamps (CLOCK_MONOTONIC at publication, after the
  tick's compute), so this is the period jitter of the controller's output;
- lateness: stamp_k - (start + k T), how long after its deadline tick k's output left (compute included);
- deadline-miss ratio: the controller runner's ``deadline_misses`` (a tick's work ended after the next
  deadline) over its ticks, from its shutdown counters in the log; skipped ticks likewise.

Baseline, same run: ``tests/toy_chain.py`` in real time (plant -> controller -> driver, trivial on_ticks;
the demo's mocap role fails in real time, see the module's report) for ``--baseline-duration`` s, the same
figures on its ``controller/desired``: what the OS, the runner and RealTimeClock give without the rig's
compute.

Reproduce: .venv/bin/python benchmarks/bench_realtime.py [--duration 300] [--no-doc]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import numpy as np
from benchout import row as result_row
from benchout import save
from hoststeal import cpu_times, describe, steal_share

ROOT = Path(__file__).resolve().parents[1]
TOY_CHAIN = str(ROOT / "tests" / "toy_chain.py")  # the bus-only baseline chain
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

HEADING = "## Real-time jitter"
SCENARIO = "inspection_2020_lab"
PERIOD_NS = 10_000_000
BAR_JITTER_P99_MS = 2.0
BAR_MISS_RATIO = 0.001


def figures(ticks: np.ndarray, stamps: np.ndarray, start_ns: int, perf: dict | None) -> dict:
    dk = np.diff(ticks)
    jitter = np.abs(np.diff(stamps) - dk * PERIOD_NS) * 1e-6  # ms
    lateness = (stamps - (start_ns + ticks * PERIOD_NS)) * 1e-6
    n = int(perf["ticks"]) if perf else len(ticks)
    return {
        "n": len(ticks),
        "jitter_p50": float(np.percentile(jitter, 50)),
        "jitter_p99": float(np.percentile(jitter, 99)),
        "jitter_max": float(jitter.max()),
        "late_p50": float(np.percentile(lateness, 50)),
        "late_p99": float(np.percentile(lateness, 99)),
        "misses": int(perf["deadline_misses"]) if perf else -1,
        "skipped": int(perf["ticks_skipped"]) if perf else -1,
        "miss_ratio": (perf["deadline_misses"] / n) if perf else float("nan"),
        "compute_p50": perf["compute_p50_ns"] * 1e-6 if perf else float("nan"),
        "compute_p99": perf["compute_p99_ns"] * 1e-6 if perf else float("nan"),
    }


def baseline(duration_s: float) -> dict:
    """The bus demo chain in real time; figures of its controller's output."""
    from bus import keys
    from bus.codec import decode
    from bus.lifecycle import Control, PassiveSubscriber
    from bus.messages import Desired, OpsEvent
    from bus.session import env_for, launcher_configs

    run_id = f"br-{uuid.uuid4().hex[:8]}"
    hub, node = launcher_configs()
    env = {**os.environ, **env_for(node)}
    names = ["plant", "controller", "driver"]  # (its mocap role needs truth before its first real-time tick)
    ticks = round(duration_s * 1e9 / PERIOD_NS)
    key_desired = keys.key(run_id, "controller/desired")
    key_events = keys.key(run_id, "ops/events")
    with Control(run_id, hub) as ctl:
        sub = PassiveSubscriber(ctl.session, run_id)
        argv = ["--run-id", run_id, "--mode", "realtime", "--ticks", str(ticks)]
        procs = [
            subprocess.Popen([sys.executable, TOY_CHAIN, r, *argv], env=env, stdout=subprocess.DEVNULL)
            for r in names
        ]
        ctl.wait_for(names, 60)
        start_ns = ctl.start(names)
        for p in procs:
            p.wait(timeout=duration_s + 60)
        samples = sub.drain()
        sub.close()
    t, s, perf = [], [], None
    for key, payload, _ in samples:
        if key == key_desired:
            m = decode(Desired, payload, key)
            t.append(m.tick)
            s.append(m.header.stamp_ns)
        elif key == key_events:
            ev = decode(OpsEvent, payload, key)
            if ev.node == "controller" and ev.kind == "info" and ev.text.startswith("{"):
                perf = json.loads(ev.text)
    return figures(np.array(t), np.array(s), start_ns, perf)


def rig(duration_s: float, out_dir: Path) -> dict:
    from rig_helpers import launch, load

    run = launch(load(SCENARIO, scenario__duration_s=duration_s), out_dir)
    if not run.outcome.ok:
        raise SystemExit(f"the rig run failed: {run.explain()}")
    log = run.log
    desired = log.decoded("controller/desired")
    start_ns = log.events("start")[0].start_ns
    f = figures(
        np.array([m.tick for m in desired]),
        np.array([m.header.stamp_ns for m in desired]),
        start_ns,
        log.perf("controller"),
    )
    tel = log.decoded("controller/telemetry")
    f["telemetry_misses"] = tel[-1].deadline_misses if tel else -1
    f["age_p99"] = {
        s: float(np.percentile([m.input_age_ns.get(s, 0) for m in tel], 99)) * 1e-6
        for s in ("robot/sensors", "mocap/pose")
    }
    return f


def row(name: str, f: dict, base: dict | None) -> str:
    ratio = f"{f['jitter_p99'] / base['jitter_p99']:.2f}" if base else "1.00"
    return (
        f"| {name} | {f['n']} | {f['jitter_p50']:.3f} | {f['jitter_p99']:.3f} | {f['jitter_max']:.1f} | "
        f"{f['late_p50']:.2f} | {f['late_p99']:.2f} | {f['misses']} ({100 * f['miss_ratio']:.3f} %) | "
        f"{f['skipped']} | {ratio} |"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0, help="wall time of the rig run [s]")
    ap.add_argument("--baseline-duration", type=float, default=60.0)
    ap.add_argument("--no-doc", action="store_true", help="print only, write no benchmarks/out file")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    t0 = cpu_times()
    base = baseline(args.baseline_duration)
    t1 = cpu_times()
    with tempfile.TemporaryDirectory() as tmp:
        r = rig(args.duration, Path(tmp))
    steal = (steal_share(t0, t1), steal_share(t1, cpu_times()))
    cmd = ".venv/bin/python benchmarks/bench_realtime.py" + (
        f" --duration {args.duration:g}" if args.duration != 300.0 else ""
    )
    ok_j = r["jitter_p99"] <= BAR_JITTER_P99_MS
    ok_m = r["miss_ratio"] <= BAR_MISS_RATIO
    section = "\n".join(
        [
            HEADING,
            "",
            f"`{SCENARIO}` (real time at 100 Hz, lab profiles, adaptive GSTA with the EKF), {args.duration:g} s "
            f"of wall time; baseline in the same run: the toy chain plant -> controller -> driver in real "
            f"time ({args.baseline_duration:g} s). Jitter: |Δ stamp − Δtick · 10 ms| between consecutive "
            f"`controller/desired` messages (stamped at publication, CLOCK_MONOTONIC); lateness: stamp − "
            f"deadline (the tick's compute included); misses: the controller runner's count (work ended after "
            f"the next deadline). 2 cores shared with the rest of the team's work (load average {load:.1f} at "
            f"the start); {describe(steal[0])} of the VM's CPU time during the baseline, {describe(steal[1])} "
            f"during the rig's run (/proc/stat, `benchmarks/hoststeal.py`). Reproduce: `{cmd}`.",
            "",
            "| chain | ticks | jitter p50 [ms] | jitter p99 [ms] | jitter max [ms] | lateness p50 [ms] | "
            "lateness p99 [ms] | deadline misses | skipped | jitter p99 / baseline |",
            "|---|---|---|---|---|---|---|---|---|---|",
            row("`tests/toy_chain.py` chain (baseline)", base, None),
            row("**the rig (`ops run`)**", r, base),
            "",
            f"Bars: jitter p99 ≤ {BAR_JITTER_P99_MS:g} ms: {'met' if ok_j else 'MISSED'} "
            f"({r['jitter_p99']:.2f} ms); deadline misses ≤ {100 * BAR_MISS_RATIO:g} %: "
            f"{'met' if ok_m else 'MISSED'} ({100 * r['miss_ratio']:.3f} %). Controller compute per tick: "
            f"p50 {r['compute_p50']:.2f} ms, p99 {r['compute_p99']:.2f} ms; input age p99: robot/sensors "
            f"{r['age_p99']['robot/sensors']:.1f} ms, mocap/pose {r['age_p99']['mocap/pose']:.1f} ms.",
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
                result_row(
                    "real time 100 Hz: controller jitter p99",
                    r["jitter_p99"],
                    "ms",
                    "toy chain",
                    base["jitter_p99"],
                    f"≤ {BAR_JITTER_P99_MS:g} ms",
                    cmd,
                ),
                result_row(
                    "real time 100 Hz: deadline misses",
                    100 * r["miss_ratio"],
                    "%",
                    "toy chain",
                    100 * base["miss_ratio"],
                    f"≤ {100 * BAR_MISS_RATIO:g} %",
                    cmd,
                ),
            ],
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
