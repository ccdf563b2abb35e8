"""Plant physics step: microseconds per Plant.step and the real-time factor, against Pinocchio's bare aba.

Measures, in one run on one core (the process is pinned to a single CPU), the Eelume 2020 plant with its
default integrator and step (RK4 at 10 ms) for the full model (added mass, drag, restoring, 12 thrusters)
in the `ideal` and `lab` profiles, a moving C-shaped robot under constant commands; one right-hand-side
evaluation (vehicle.dynamics.terms_pin + Cholesky solve); and the baseline, `pinocchio.aba` on the same
Pinocchio model (rigid body only). The items are timed in interleaved rounds, so load from other work on the
machine hits them alike; reported: median and best round of µs per call, the ratio to aba, and the real-time
factor dt / (time per step). The bar (issue 2): full model >= 20x real time.

    /work/venv/bin/python benchmarks/bench_plant.py [--steps 300] [--rounds 9] [--no-write]

Figures go to docs/benchmarks.md under "Plant physics step".
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from docsection import write_section  # noqa: E402

import vehicle
from plant_emulator import Plant, PlantConfig
from vehicle.dynamics import solve_spd, terms_pin

ROOT = Path(__file__).resolve().parent.parent
HEADING = "## Plant physics step"
COMMAND = "/work/venv/bin/python benchmarks/bench_plant.py"


def _pin_one_core() -> str:
    try:
        cpu = sorted(os.sched_getaffinity(0))[-1]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned"


def _batch_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def _plant(profile: str) -> tuple[Plant, np.ndarray, np.ndarray]:
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile(profile))
    q = np.radians([45, 0, 45, 0, 45, 0, 45, 0])
    zeta = np.r_[0.2, 0.1, -0.1, 0.05, 0.1, -0.1, np.full(8, 0.1)]
    plant.reset(q=q, zeta=zeta)
    return plant, np.full(12, 30.0), np.full(8, 1.0)


def measure(steps: int, rounds: int) -> dict:
    dt = PlantConfig().step_s
    items = {}
    for profile in ("ideal", "lab"):
        plant, u, tau = _plant(profile)
        for _ in range(50):
            plant.step(u, tau, dt)  # warm-up
        items[profile] = (lambda p=plant, u=u, tau=tau: p.step(u, tau, dt), steps)
    plant, _, _ = _plant("ideal")
    m, d = plant.model, plant.data
    xp, vp, th = plant._xp.copy(), plant._vp.copy(), np.full(12, 10.0)
    tau14 = np.zeros(14)

    def rhs():
        M, h = terms_pin(m, d, xp, vp, None, thrust=th)
        return solve_spd(M, tau14 - h)

    pd = m.pin.createData()
    items["rhs"] = (rhs, 4 * steps)
    items["aba"] = (lambda: pin.aba(m.pin, pd, xp, vp, tau14), 40 * steps)
    samples = {k: [] for k in items}
    for _ in range(rounds):
        for key, (fn, n) in items.items():
            samples[key].append(_batch_us(fn, n))
    out = {k: (statistics.median(v), min(v)) for k, v in samples.items()}
    out["dt"] = dt
    return out


def report(r: dict, where: str) -> str:
    dt, aba = r["dt"], r["aba"][0]
    rows = [
        ("pinocchio.aba, rigid body only (baseline)", r["aba"], False),
        ("one RHS evaluation: M, h (hydro), Cholesky", r["rhs"], False),
        ("Plant.step, ideal profile (full hydro, 12 thrusters)", r["ideal"], True),
        ("Plant.step, lab profile (+ thruster lag, joint delay)", r["lab"], True),
    ]
    lines = [
        HEADING,
        "",
        f"Eelume 2020, default integrator and step (RK4 at {dt * 1e3:g} ms: 4 RHS evaluations per step), "
        "a moving C-shaped robot under constant commands; interleaved rounds, median (best) per call, "
        f"one core ({where}), 2 cores shared with the rest of the team's work. Baseline: `pinocchio.aba` "
        "on the same Pinocchio model in the same run. Bar: the full model at >= 20x real time (median). "
        f"Reproduce: `{COMMAND}`.",
        "",
        "| item | µs per call, median (best) | median / aba median | real-time factor, median (best) |",
        "|---|---|---|---|",
    ]
    for name, (med, best), is_step in rows:
        rtf = f"{dt / (med * 1e-6):.1f}x ({dt / (best * 1e-6):.1f}x)" if is_step else ""
        lines.append(f"| {name} | {med:.1f} ({best:.1f}) | {med / aba:.1f} | {rtf} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="plant steps per round")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--no-write", action="store_true", help="print only, leave docs/benchmarks.md alone")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.rounds < 1:
        ap.error("--steps and --rounds must be >= 1")
    where = _pin_one_core()
    text = report(measure(args.steps, args.rounds), where)
    print(text)
    print(f"reproduce: {COMMAND}")
    if not args.no_write:
        write_section(HEADING, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
