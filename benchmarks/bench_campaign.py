"""Campaign throughput: sim seconds per wall second of a campaign of `--runs` lockstep runs of
``inspection_2020_short`` (2020 robot, ideal, adaptive GSTA / PID, the Zenoh rig) of `--duration` s each, with
1 and 2 local workers and 2 Dask workers (a LocalCluster, run directories returned as bytes), each beside a
single run's factor measured in the same invocation (one campaign job, `ops.campaign.run_job`: start-up,
the run, analysis; before the campaigns and after them). Per-run overhead and rig factor come from two single
runs of different lengths (wall = overhead + sim / factor); with the 2-worker speed-up they give an estimate
(not a measurement) of the wall time of every shipped campaign.

``--transport inproc`` runs every job (single and campaign) on the in-process lockstep transport
(``scenario.transport``, issue 9 part 1) where that transport exists; the default is the Zenoh rig.

Reproduce: .venv/bin/python benchmarks/bench_campaign.py [--runs 4] [--duration 5] [--transport zenoh|inproc]
[--no-dask] [--doc]
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from hoststeal import cpu_times, steal_share

from ops import campaign

TRANSPORT = "zenoh"
FAILURES: list[str] = []
"""Failed runs (single or in a campaign) of this invocation, reported under the table."""


def _campaign(runs: int, duration: float, name: str) -> campaign.Campaign:
    seeds = list(range(1, (runs + 1) // 2 + 1))
    raw = {
        "campaign": {
            "name": name,
            "description": "bench",
            "scenario": "inspection_2020_short",
            "duration_s": duration,
            "seeds": seeds,
        },
        "matrix": {"controller": ["gsta_adaptive", "pid"]},
    }
    if TRANSPORT != "zenoh":
        raw["matrix"]["transport"] = [TRANSPORT]
    c = campaign.parse(raw)
    return dataclasses.replace(c, runs=c.runs[:runs])


def single(duration: float, tmp: Path) -> tuple[float, float]:
    """(sim s, wall s) of one campaign job (start-up, run, analysis)."""
    spec = _campaign(1, duration, f"single{duration:g}").runs[0]
    t0 = time.monotonic()
    res = campaign.run_job(
        {
            "run_id": spec.run_id,
            "resolved": spec.resolved,
            "info": {},
            "runs_dir": str(tmp / f"single-{time.time_ns()}"),
            "storage": "shared",
        }
    )
    wall = time.monotonic() - t0
    if res["status"] != "completed":
        FAILURES.append(res["reason"])
        if len(FAILURES) > 6:
            raise SystemExit(f"single runs keep failing: {FAILURES}")
        return single(duration, tmp)  # a loaded host's lossy end of run: measure again (reported)
    return res["sim_s"], wall


def run(c: campaign.Campaign, tmp: Path, **kw) -> float:
    err = io.StringIO()
    res = campaign.run_campaign(c, tmp / f"{c.name}-{time.time_ns()}", out=err, report=False, **kw)
    FAILURES.extend(reason for _, reason in res.failed)
    return sum(r.duration_s for r in c.runs if r.run_id not in dict(res.failed)) / res.wall_s


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--no-dask", action="store_true")
    p.add_argument("--transport", default="zenoh", help="scenario.transport of every job (default zenoh)")
    p.add_argument("--doc", action="store_true", help="also write the output into docs/campaigns.md")
    args = p.parse_args()
    global TRANSPORT
    TRANSPORT = args.transport
    lines: list[str] = []

    def emit(text: str = "") -> None:
        """Print a line of the result (and keep it for --doc)."""
        lines.append(text)
        print(text, flush=True)

    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    steal0 = cpu_times()
    load0 = os.getloadavg()[0]
    t_load = time.monotonic()
    rows = []
    s_short = single(2.0, tmp)
    s_long = single(args.duration * 4, tmp)
    before = s_long[0] / s_long[1]
    c = _campaign(args.runs, args.duration, "bench")
    rows.append(("local, 1 worker", run(c, tmp, workers=1, executor="local")))
    rows.append(("local, 2 workers", run(c, tmp, workers=2, executor="local")))
    if not args.no_dask:
        rows.append(
            ("dask LocalCluster, 2 workers (bytes)", run(c, tmp, workers=2, executor="dask", storage="bytes"))
        )
    s_after = single(args.duration * 4, tmp)
    after = s_after[0] / s_after[1]
    steal = steal_share(steal0, cpu_times())
    factor_single = statistics.mean([before, after])
    # wall = overhead + sim / rig factor, from the short and the long single run
    b = (s_long[1] - s_short[1]) / (s_long[0] - s_short[0])
    a = s_short[1] - b * s_short[0]
    speedup = dict(rows)["local, 2 workers"] / dict(rows)["local, 1 worker"]
    emit(
        f"bench_campaign: {args.runs} runs x {args.duration:g} s of inspection_2020_short "
        f"({TRANSPORT} transport), "
        f"{time.monotonic() - t_load:.0f} s of wall in all; host steal "
        + (f"{100 * steal:.1f} %" if steal is not None else "n/a")
        + f"; load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end (2 cores)"
    )
    emit()
    emit("| executor | campaign sim s / wall s | single run (same invocation) | campaign / single |")
    emit("|---|---|---|---|")
    for name, thr in rows:
        emit(f"| {name} | {thr:.3f} | {factor_single:.3f} | {thr / factor_single:.2f} |")
    emit()
    emit(
        f"single {args.duration * 4:g} s job: {before:.3f} before, {after:.3f} after the campaigns; per-run "
        f"overhead (start-up, stop, analysis) {a:.1f} s, rig factor {1 / b:.2f}x real time; "
        f"2-worker speed-up "
        f"{speedup:.2f}"
    )
    if FAILURES:
        emit()
        emit(
            f"{len(FAILURES)} run(s) failed and are left out of the figures (single runs were redone): "
            + "; ".join(sorted(set(FAILURES)))
        )
    emit()
    emit("| campaign | runs | sim s | estimated wall, 1 worker | estimated wall, 2 workers |")
    emit("|---|---|---|---|---|")
    total1 = total2 = 0.0
    for f in sorted(campaign.CAMPAIGN_DIR.glob("*.toml")):
        cc = campaign.load(f)
        w1 = sum(a + b * r.duration_s if r.mode == "lockstep" else a + r.duration_s for r in cc.runs)
        w2 = w1 / speedup
        if f.stem.startswith("thesis_") or f.stem == "seeds":
            total1 += w1
            total2 += w2
        emit(f"| {f.stem} | {len(cc.runs)} | {cc.sim_s:g} | {w1 / 60:.1f} min | {w2 / 60:.1f} min |")
    emit(f"| all thesis campaigns and seeds | | | {total1 / 60:.1f} min | {total2 / 60:.1f} min |")
    emit()
    emit(
        "Reproduce: .venv/bin/python benchmarks/bench_campaign.py "
        f"--runs {args.runs} --duration {args.duration:g}"
    )
    if args.doc:
        doc = Path(__file__).resolve().parents[1] / "docs" / "campaigns.md"
        text = doc.read_text()
        start, end = "<!-- bench_campaign -->", "<!-- /bench_campaign -->"
        i, j = text.index(start) + len(start), text.index(end)
        doc.write_text(text[:i] + "\n" + "\n".join(lines) + "\n" + text[j:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
