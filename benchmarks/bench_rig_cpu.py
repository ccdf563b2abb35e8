"""The five-process lockstep rig, before and after a change of the bus and node wiring, in the same run:
real-time factor, wall time per tick and CPU per tick of every process.

    .venv/bin/python benchmarks/bench_rig_cpu.py --base-ref REF [--owned PATH ...] [--duration 20]
        [--rounds 3] [--label TEXT] [--no-doc]

Two source trees are built from ``HEAD`` (``git archive``): "before" with the files of this work (``--owned``;
default ``bus/``, ``plant_emulator/node.py``, ``mocap_bridge/node.py``, ``thruster_driver/node.py``) taken
from `--base-ref`, "after" with them taken from the working tree; everything else is the same in both. Rounds
alternate before/after; each round, in a child process whose PYTHONPATH is that tree (the node processes
inherit it), runs ``ops.launcher.run_scenario`` of ``inspection_2020`` (lockstep) twice, `--short` and
`--duration` s of sim time, while a sampler thread reads /proc utime+stime of each child process every 10 ms.
The differences of the two runs cancel start-up and shutdown: the real-time factor is the extra sim time over
the extra wall time, CPU per tick each process's extra CPU over the extra ticks; "launcher" is the `ops run`
process itself (its passive subscription and its supervision). Medians over the rounds; the recorder-stamped
RTF (as benchmarks/bench_lockstep.py measures it) is reported beside.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from benchout import save

ROOT = Path(__file__).resolve().parents[1]
HEADING = "## Rig performance work"
SCENARIO = "inspection_2020"
OWNED = ("bus", "plant_emulator/node.py", "mocap_bridge/node.py", "thruster_driver/node.py")
PROCS = {
    "plant_emulator": "plant",
    "mocap_bridge": "mocap",
    "controller": "controller",
    "thruster_driver": "driver",
    "ops.recorder": "recorder",
}
TICK = os.sysconf("SC_CLK_TCK")


def _cpu_ns(pid: int) -> int | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) * 1_000_000_000 // TICK


def _children() -> dict[int, str]:
    me, out = os.getpid(), {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != me:
                continue
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        for i, a in enumerate(cmd):
            if a == b"-m" and i + 1 < len(cmd):
                name = PROCS.get(cmd[i + 1].decode())
                if name:
                    out[int(d.name)] = name
    return out


def run_once(duration_s: float, scenario: str) -> dict:
    """One rig run (``ops run`` as the tests launch it) with the /proc sampler: its wall time, each process's
    total CPU at its end, the recorder-based RTF and the nodes' perf counters."""
    sys.path.insert(0, str(ROOT / "tests"))
    from rig_helpers import launch, load

    last: dict[str, int] = {}
    stop = threading.Event()

    def sample():
        pids: dict[int, str] = {}
        last_scan = 0.0
        while not stop.is_set():
            if len(pids) < len(PROCS) and time.monotonic() - last_scan > 0.2:  # /proc scan: until all found
                pids.update(_children())
                last_scan = time.monotonic()
            for pid, name in pids.items():
                c = _cpu_ns(pid)
                if c is not None:
                    last[name] = c
            time.sleep(0.01)  # a node may exit within tens of ms of its last tick

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    cpu0 = _cpu_ns(os.getpid())
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        run = launch(load(scenario, scenario__duration_s=duration_s, scenario__mode="lockstep"), Path(tmp))
        wall = time.monotonic() - t0
        stop.set()
        th.join()
        last["launcher"] = _cpu_ns(os.getpid()) - cpu0
        if not run.outcome.ok:
            raise SystemExit(f"the rig run failed: {run.explain()}")
        clock = [r.publish_ns for r in run.log.by_suffix["clock"]]  # receive instants
        nodes = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")
        perf = {n: run.log.perf(n) for n in nodes}
    return {
        "wall": wall,
        "cpu": dict(last),
        "ticks": len(clock) - 1,
        "rtf_recorder": (len(clock) - 1) * 0.01 / ((clock[-1] - clock[0]) * 1e-9),
        "compute_p50_us": {n: p["compute_p50_ns"] / 1e3 for n, p in perf.items() if p},
    }


def round_child(duration_s: float, scenario: str = SCENARIO, short_s: float = 5.0) -> dict:
    """A short and a long run; their differences remove start-up and shutdown exactly: RTF = extra sim time
    over extra wall time, CPU per tick = each process's extra CPU over the extra ticks."""
    sys.path.insert(0, str(ROOT / "tests"))
    from rig_helpers import load

    import ops.launcher  # noqa: F401  (the launcher's imports: not in the launcher's per-run CPU)

    load(scenario)  # the scenario's validation imports every package's config (pinocchio, scipy)
    a, b = run_once(short_s, scenario), run_once(duration_s, scenario)
    ticks = b["ticks"] - a["ticks"]
    cpu = {n: (b["cpu"][n] - a["cpu"][n]) / ticks / 1e3 for n in b["cpu"] if n in a["cpu"]}
    wall = b["wall"] - a["wall"]
    return {
        "rtf": ticks * 0.01 / wall,
        "per_tick_ms": wall / ticks * 1e3,
        "cpu_us": cpu,
        "rtf_recorder": b["rtf_recorder"],
        "compute_p50_us": b["compute_p50_us"],
    }


def build_tree(dest: Path, ref_for_owned: str | None, owned=OWNED) -> None:
    """HEAD, with the `owned` files from `ref_for_owned` (a git ref) or from the working tree (None)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    for path in owned:
        target = dest / path
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
        if ref_for_owned is None:
            src = ROOT / path
            if src.is_dir():
                shutil.copytree(src, target, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(src, target)
        else:
            data = subprocess.run(
                ["git", "archive", ref_for_owned, path], cwd=ROOT, check=True, capture_output=True
            ).stdout
            subprocess.run(["tar", "-x", "-C", str(dest)], input=data, check=True)


def run_round(tree: Path, duration_s: float, scenario: str = SCENARIO, short_s: float = 5.0) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [
            sys.executable,
            __file__,
            "--child",
            str(duration_s),
            "--scenario",
            scenario,
            "--short",
            str(short_s),
        ],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if out.returncode != 0:
        raise SystemExit(f"round failed in {tree}:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def summarize(rounds: list[dict]) -> dict:
    names = sorted({n for r in rounds for n in r["cpu_us"]})
    return {
        "rtf": float(np.median([r["rtf"] for r in rounds])),
        "per_tick_ms": float(np.median([r["per_tick_ms"] for r in rounds])),
        "cpu_us": {n: float(np.median([r["cpu_us"].get(n, np.nan) for r in rounds])) for n in names},
        "rtf_recorder": float(np.median([r["rtf_recorder"] for r in rounds])),
        "compute_p50_us": {
            n: float(np.median([r["compute_p50_us"].get(n, np.nan) for r in rounds]))
            for n in rounds[0]["compute_p50_us"]
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-ref", default="HEAD", help="git ref of the 'before' versions of the owned files")
    ap.add_argument("--duration", type=float, default=20.0, help="sim time per rig run [s]")
    ap.add_argument("--rounds", type=int, default=3, help="rounds per variant, interleaved")
    ap.add_argument("--label", default="", help="docs sub-heading (what changed); empty: print only")
    ap.add_argument("--no-doc", action="store_true")
    ap.add_argument("--scenario", default=SCENARIO, help="scenario (run in lockstep whatever its mode)")
    ap.add_argument("--short", type=float, default=5.0, help="sim time of the short run of each round [s]")
    ap.add_argument(
        "--owned",
        nargs="+",
        default=list(OWNED),
        help="the paths taken from --base-ref in 'before' (default: the bus and the node wiring)",
    )
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(round_child(args.child, args.scenario, args.short)), flush=True)
        return 0
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_rig_cpu_") as tmp:
        before, after = Path(tmp) / "before", Path(tmp) / "after"
        build_tree(before, args.base_ref, args.owned)
        build_tree(after, None, args.owned)
        res = {"before": [], "after": []}
        for _ in range(args.rounds):
            for name, tree in (("before", before), ("after", after)):
                r = run_round(tree, args.duration, args.scenario, args.short)
                res[name].append(r)
                cpu = {k: round(v) for k, v in r["cpu_us"].items()}
                print(f"{name}: RTF {r['rtf']:.2f}x, cpu {json.dumps(cpu)}", flush=True)
    s = {k: summarize(v) for k, v in res.items()}
    names = [
        n
        for n in ("plant", "mocap", "controller", "driver", "recorder", "launcher")
        if n in s["before"]["cpu_us"]
    ]
    head = (
        "| variant | RTF | wall per tick [ms] | " + " | ".join(f"{n} CPU" for n in names) + " | total CPU |"
    )
    rows = [head, "|---" * (len(names) + 4) + "|"]
    for v in ("before", "after"):
        c = s[v]["cpu_us"]
        rows.append(
            f"| {v} | {s[v]['rtf']:.2f}x | {s[v]['per_tick_ms']:.2f} | "
            + " | ".join(f"{c[n]:.0f}" for n in names)
            + f" | {sum(c[n] for n in names):.0f} |"
        )
    rows += [
        "",
        "| variant | RTF from the recorder's clock stamps | "
        + " | ".join(f"{n} on_tick p50 [µs]" for n in s["before"]["compute_p50_us"])
        + " |",
        "|---" * (2 + len(s["before"]["compute_p50_us"])) + "|",
    ]
    for v in ("before", "after"):
        rows.append(
            f"| {v} | {s[v]['rtf_recorder']:.2f}x | "
            + " | ".join(f"{c:.0f}" for c in s[v]["compute_p50_us"].values())
            + " |"
        )
    ratio = s["after"]["rtf"] / s["before"]["rtf"]
    cmd = (
        f".venv/bin/python benchmarks/bench_rig_cpu.py --base-ref {args.base_ref} --duration "
        f"{args.duration:g} --rounds {args.rounds}"
        + ("" if list(args.owned) == list(OWNED) else " --owned " + " ".join(args.owned))
        + (f" --scenario {args.scenario}" if args.scenario != SCENARIO else "")
    )
    text = " ".join(
        [
            f"`{args.scenario}` lockstep, {args.rounds} interleaved rounds per variant (median);",
            f"each round is an `ops run` of {args.short:g} s and one of {args.duration:g} s of sim time, and the",
            "figures are their differences (start-up and shutdown cancel): RTF = extra sim time / extra wall",
            "time of the whole run, CPU per tick = each process's extra CPU (/proc utime+stime at its end) /",
            'extra ticks, in µs; "launcher" is the `ops run` process (its passive subscription to the run and',
            "its supervision). The RTF from the recorder's first and last clock stamps (the measure of",
            "benchmarks/bench_lockstep.py) is beside it: with the nodes on SCHED_FIFO the recorder (ordinary",
            "scheduling) can fall behind and stamp some ticks late, so that figure can be off either way.",
            f"Before: {', '.join(f'`{p}`' for p in args.owned)} at `{args.base_ref}`; after: the working tree;"
            " all other files",
            f"identical. Load average {load:.1f} at the start (2 shared cores). RTF after / before: {ratio:.2f}.",
            f"Reproduce: `{cmd}`.",
        ]
    )
    block = "\n".join([text, "", *rows, ""])
    print(block)
    if args.label and not args.no_doc:
        save(__file__, HEADING, f"### {args.label}\n\n{block}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
