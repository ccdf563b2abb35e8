"""Plant physics step: microseconds per Plant.step and the real-time factor, against Pinocchio's bare aba.

Measures, in one run on one core (the process is pinned to a single CPU), the Eelume 2020 plant with its
default integrator and step (RK4 at 10 ms) for the full model (added mass, drag, restoring, 12 thrusters)
in the `ideal` and `lab` profiles, a moving C-shaped robot under constant commands; one right-hand-side
evaluation (vehicle.dynamics.terms_pin + Cholesky solve); and the baseline, `pinocchio.aba` on the same
Pinocchio model (rigid body only). The items are timed in interleaved rounds, so load from other work on the
machine hits them alike; reported: median and best round of µs per call, the ratio to aba, and the real-time
factor dt / (time per step). The bar (issue 2): full model >= 20x real time.

For the lockstep rig (issue 4), where only the plant's work after the command arrives lies on the tick's
chain: the step after `Plant.prepare()` (each step timed alone, prepare() run before it off the clock),
prepare() alone, the truth readout `Plant.link_poses()` against what the node did before it
(`link_states()` + `matrices_to_quaternions`, copied here from plant_emulator/node.py at fabce19), and the
plant's whole on-chain tick both ways (step, state, link poses with quaternions). The real-time factor is
given for whole steps only.

    .venv/bin/python benchmarks/bench_plant.py [--steps 300] [--rounds 9] [--no-write]

Figures go to benchmarks/out/ (run_all: docs/benchmarks.md) under "Plant physics step".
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
from benchout import row, save

import vehicle
from plant_emulator import Plant, PlantConfig
from vehicle.dynamics import solve_spd, terms_pin

ROOT = Path(__file__).resolve().parent.parent
HEADING = "## Plant physics step"
COMMAND = ".venv/bin/python benchmarks/bench_plant.py"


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


def matrices_to_quaternions(R: np.ndarray) -> np.ndarray:
    """The node's conversion before link_poses() (fabce19): per matrix through pin.Quaternion, w >= 0."""
    q = np.empty((len(R), 4))
    for i, r in enumerate(R):
        q[i] = pin.Quaternion(r).coeffs()
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.where(q[:, 3:4] < 0.0, -1.0, 1.0)


def _split_us(prep, fn, n: int) -> float:
    """µs per call of fn alone, prep() run before each call outside the clock."""
    clock, total = time.perf_counter, 0.0
    for _ in range(n):
        prep()
        t0 = clock()
        fn()
        total += clock() - t0
    return total / n * 1e6


def _plant(profile: str) -> tuple[Plant, np.ndarray, np.ndarray]:
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile(profile))
    q = np.radians([45, 0, 45, 0, 45, 0, 45, 0])
    zeta = np.r_[0.2, 0.1, -0.1, 0.05, 0.1, -0.1, np.full(8, 0.1)]
    plant.reset(q=q, zeta=zeta)
    return plant, np.full(12, 30.0), np.full(8, 1.0)


def _tick_before(p: Plant, u, tau, dt):
    """What the node did on the chain before (fabce19): step, state, link_states(), the quaternions."""
    p.step(u, tau, dt)
    _ = p.state
    matrices_to_quaternions(p.link_states().rotation)


def _tick_after(p: Plant, u, tau, dt):
    """The same with this module's pieces: the step after prepare(), state, link_poses()."""
    p.step(u, tau, dt)
    _ = p.state
    p.link_poses()


def measure(steps: int, rounds: int) -> dict:
    """{item: (median µs, best µs)}: every item timed once per round, rounds interleaved. A timer of None
    means the item's function times itself and returns µs per call."""
    dt = PlantConfig().step_s
    items = {}
    for profile in ("ideal", "lab"):
        plant, u, tau = _plant(profile)
        after, _, _ = _plant(profile)
        for _ in range(50):
            plant.step(u, tau, dt)  # warm-up
            after.prepare()
            after.step(u, tau, dt)
        items[profile] = (lambda p=plant, u=u, tau=tau: p.step(u, tau, dt), steps)
        step_after = lambda p=after, u=u, tau=tau: p.step(u, tau, dt)  # noqa: E731
        items[f"{profile}_after"] = (lambda p=after, f=step_after: _split_us(p.prepare, f, steps), None)
    plant, u, tau = _plant("ideal")
    for _ in range(50):
        plant.step(u, tau, dt)
    items["prepare"] = (plant.prepare, 4 * steps)
    items["link_poses"] = (plant.link_poses, 20 * steps)
    readout = lambda p=plant: matrices_to_quaternions(p.link_states().rotation)  # noqa: E731
    items["link_states_quat"] = (readout, 20 * steps)
    before, _, _ = _plant("ideal")
    after, _, _ = _plant("ideal")
    items["tick_before"] = (lambda p=before: _tick_before(p, u, tau, dt), steps)
    tick_after = lambda p=after: _tick_after(p, u, tau, dt)  # noqa: E731
    items["tick_after"] = (lambda p=after, f=tick_after: _split_us(p.prepare, f, steps), None)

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
            samples[key].append(fn() if n is None else _batch_us(fn, n))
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
        ("Plant.prepare() alone (M factored, h without thrust, B; ideal)", r["prepare"], False),
        ("Plant.step after prepare(), ideal (the part after the command)", r["ideal_after"], False),
        ("Plant.step after prepare(), lab", r["lab_after"], False),
        ("truth readout before: link_states() + matrices_to_quaternions", r["link_states_quat"], False),
        ("truth readout: Plant.link_poses()", r["link_poses"], False),
        ("plant on-chain tick before: step + state + link_states + quaternions", r["tick_before"], False),
        ("plant on-chain tick: step after prepare() + state + link_poses()", r["tick_after"], False),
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
    ap.add_argument("--no-write", action="store_true", help="print only, write no benchmarks/out file")
    ap.add_argument("--quick", action="store_true", help="a short run (60 steps, 3 rounds), for a check")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.rounds = 60, 3
    if args.steps < 1 or args.rounds < 1:
        ap.error("--steps and --rounds must be >= 1")
    where = _pin_one_core()
    r = measure(args.steps, args.rounds)
    text = report(r, where)
    print(text)
    print(f"reproduce: {COMMAND}")
    if not args.no_write:
        us, aba = r["ideal"][0], r["aba"][0]
        figure = f"Plant.step, ideal profile ({r['dt'] / (us * 1e-6):.1f}x real time on one core)"
        rows = [
            row(
                figure,
                us,
                "µs",
                "pinocchio.aba",
                aba,
                f"≥ 20x real time ({r['dt'] * 1e6 / 20:.0f} µs)",
                COMMAND,
            )
        ]
        save(__file__, HEADING, text, rows, quick=args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
