"""Per-call cost of the control laws and their supporting pieces (the law's share of the 1 ms tick).

    .venv/bin/python benchmarks/bench_laws.py [--n 10000] [--no-write]

Each item is called `n` times on a fixed, realistic input (2020 robot, C-shape, 14 coordinates) after 500
warm-up calls; p50 and p99 of the per-call wall time (perf_counter_ns). Baseline, measured in the same run:
one numpy 14x14 `np.linalg.solve` (a fixed unit of small-matrix work on this machine), so the ratios travel
between machines better than the microseconds. The model-based laws (SMC's g_hat, FL) call the vehicle
package's mass_matrix / bias, so their figures include those.
Figures go to benchmarks/out/ (run_all: docs/benchmarks.md) under
"Control laws".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchout import save  # noqa: E402

from controller import laws, surfaces  # noqa: E402
from controller.hosmo import Hosmo, HosmoParams  # noqa: E402
from controller.references import Reference, Schedule  # noqa: E402

HEADING = "## Control laws"


def timed(fn, n: int) -> np.ndarray:
    for _ in range(500):
        fn()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn()
        out[i] = time.perf_counter_ns() - t0
    return out / 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)

    import vehicle

    model = vehicle.build(vehicle.eelume_2020(base_link=5), vehicle.Hydro())
    data = vehicle.Data(model)
    q = np.radians([55, 0, 55, 0, 55, 0, 55, 0])
    x = vehicle.configuration((0.05, -0.03, -1.0), surfaces.quaternion_from_euler([0.02, -0.03, 0.05]), q)
    rng = np.random.default_rng(0)
    zeta = rng.normal(0, 0.05, 14)
    args_te = (x, zeta, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0], q, np.zeros(3), np.zeros(3), np.zeros(8))
    err = surfaces.tracking_error(*args_te)
    err_sr = err._replace(zeta_r=rng.normal(0, 0.05, 14))

    A = rng.normal(size=(14, 14))
    A = A @ A.T + 14 * np.eye(14)
    b = rng.normal(size=14)
    rows = [("np.linalg.solve 14x14 (baseline)", lambda: np.linalg.solve(A, b))]
    rows.append(("surfaces.tracking_error (2.9)", lambda: surfaces.tracking_error(*args_te)))
    cases = [
        ("sta_adaptive", "table_6_2", err),
        ("gsta", "table_6_3", err),
        ("gsta_adaptive", "table_6_1", err),
        ("pid", "table_6_4", err),
        ("gsta_adaptive", "table_7_2", err_sr),
        ("smc", "section_7_4_2_smc", err_sr),
        ("fl", "section_7_4_2_fl", err_sr),
    ]
    for name, preset, e in cases:
        law = laws.make(name, preset, model=(model, data))
        label = f"{name} ({preset}, surface {law.surface})"
        rows.append((label, lambda law=law, e=e: law.update(0.0, 0.01, e)))
    obs = Hosmo(HosmoParams(L=0.1), 14)
    y = np.r_[x[:3], surfaces.euler_from_quaternion(x[3:7]), q]
    obs.reset(y)
    rows.append(("hosmo.update (3.10)-(3.11)", lambda: obs.update(0.01, y)))
    ref = Reference(Schedule.from_mapping({"times_s": [0, 1e9], "x_m": [0, 1], "yaw_deg": [0, 30]}))
    tick = iter(np.arange(1, 10**6) * 0.01)
    rows.append(("references.Reference.update (tick)", lambda: ref.update(next(tick))))

    results = [(label, timed(fn, args.n)) for label, fn in rows]
    base50, base99 = np.percentile(results[0][1], 50), np.percentile(results[0][1], 99)
    lines = [
        HEADING,
        "",
        f"Per call, {args.n} calls each after 500 warm-up calls, 2020 robot in the C-shape, "
        "14 coordinates; 2 cores shared with the rest of the team's work. Baseline: one 14x14 "
        "`np.linalg.solve` in the same run. Reproduce: "
        f"`.venv/bin/python benchmarks/bench_laws.py --n {args.n}`.",
        "",
        "| item | p50 [µs] | p99 [µs] | p50 / baseline p50 | p99 / baseline p99 |",
        "|---|---|---|---|---|",
    ]
    for label, t in results:
        p50, p99 = np.percentile(t, 50), np.percentile(t, 99)
        lines.append(f"| {label} | {p50:.1f} | {p99:.1f} | {p50 / base50:.1f} | {p99 / base99:.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    print(f"reproduce: .venv/bin/python benchmarks/bench_laws.py --n {args.n}")
    if not args.no_write:
        save(__file__, HEADING, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
