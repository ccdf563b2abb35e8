"""What the Foxglove channels cost the recorder: `ops.recorder.McapLog.write` of a lockstep tick's messages
(truth, sensors, clock, mocap, desired, telemetry, driver command: tests/test_ops_recorder.py's tick) with the
`ops.foxglove.FoxgloveScene` of the 2020 robot, against the same log without it (the baseline), same run,
interleaved rounds. Reported: CPU time per tick [µs] of each (medians), the ratio, and the bytes per tick.

Reproduce: .venv/bin/python benchmarks/bench_recorder_foxglove.py [--ticks 3000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def one(path: Path, ticks: int, payloads, foxglove: bool) -> tuple[float, int]:
    from bus import keys
    from ops.foxglove import FoxgloveScene
    from ops.monitor_scene import Geometry
    from ops.recorder import McapLog

    scene = FoxgloveScene(Geometry.from_name("eelume_2020")) if foxglove else None
    log = McapLog(path, "bench", foxglove=scene)
    keyed = [[(keys.key("bench", s), p) for s, p in tick] for tick in payloads]
    t0 = time.process_time()
    for k in range(ticks):
        for key, p in keyed[k % len(keyed)]:
            log.write(key, p, k)
    log.finish()
    return (time.process_time() - t0) / ticks * 1e6, path.stat().st_size


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args(argv)
    from bus import codec
    from tests.test_ops_recorder import tick_messages

    payloads = [[(s, codec.encode(m)) for s, m in tick_messages(k)] for k in range(100)]
    res: dict[str, list[float]] = {"without": [], "with": []}
    size: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as d:
        for r in range(args.rounds):
            for name, fox in (("without", False), ("with", True)):
                us, b = one(Path(d) / f"{name}{r}.mcap", args.ticks, payloads, fox)
                res[name].append(us)
                size[name] = b
    med = {k: statistics.median(v) for k, v in res.items()}
    out = {
        "us_per_tick": med,
        "ratio_with_over_without": med["with"] / med["without"],
        "file_bytes_per_tick": {k: v / args.ticks for k, v in size.items()},
        "ticks": args.ticks,
        "rounds": args.rounds,
        "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
