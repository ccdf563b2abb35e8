"""Rerun replay of a finished log: columns (``ops.monitor.replay``: every message, sent with
``rerun.send_columns`` per entity and archetype) against the baseline of one ``log`` call per message (the
live monitor's path, ``columns=False``), same log, same run, interleaved.

The log: ``--ticks`` ticks of the real 2020 plant written by the real recorder (tests/log_helpers.py: truth,
clock, mocap, desired, telemetry per tick, the Foxglove channels). Each variant replays it at full rate (no
decimation) into an .rrd file; reported per variant: the median wall time over ``--rounds``, the .rrd size,
the chunk count (``rerun rrd print``), and the ratio baseline / columns.

Reproduce: .venv/bin/python benchmarks/bench_replay.py [--ticks 2000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=2000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "bench_replay.json")
    args = p.parse_args(argv)
    from log_helpers import write_plant_log

    from ops import monitor

    rerun = str(Path(sys.executable).with_name("rerun"))
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "run.mcap"
        write_plant_log(log, n=args.ticks)
        times: dict[str, list[float]] = {"columns": [], "per_message": []}
        sizes, chunks = {}, {}
        for _ in range(args.rounds):
            for name, columns in (("per_message", False), ("columns", True)):
                rrd = Path(d) / f"{name}.rrd"
                t0 = time.perf_counter()
                monitor.replay(log, sink=f"save {rrd}", columns=columns)
                times[name].append(time.perf_counter() - t0)
                sizes[name] = rrd.stat().st_size
                out = subprocess.run(
                    [rerun, "rrd", "print", str(rrd)], capture_output=True, text=True, check=True
                ).stdout
                chunks[name] = out.count("Chunk(")
    med = {k: statistics.median(v) for k, v in times.items()}
    result = {
        "ticks": args.ticks,
        "rounds": args.rounds,
        "wall_s": med,
        "rrd_bytes": sizes,
        "chunks": chunks,
        "ratio_per_message_over_columns": med["per_message"] / med["columns"],
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "command": "benchmarks/bench_replay.py " + " ".join(argv or sys.argv[1:]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for k in ("per_message", "columns"):
        print(f"{k:<12} {med[k]:7.2f} s  {sizes[k] / 1e6:7.2f} MB  {chunks[k]:6d} chunks")
    print(f"ratio per_message / columns: {result['ratio_per_message_over_columns']:.2f}x  -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
