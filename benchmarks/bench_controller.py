"""Controller compute per tick: adaptive GSTA + EKF + SRMTP + allocation, 2020 robot (bar: wall p99 <= 1 ms).

The controller (controller.core.Controller, the code the node runs) closes the loop around the plant
(plant_emulator.Plant, ideal profile, its default integrator) for --ticks ticks at 100 Hz; each tick's
controller compute and plant step are timed separately (wall: perf_counter_ns, CPU: thread_time_ns), so the
plant's step time is the baseline measured in the same run. The process is pinned to one core (--cpu).

--before REV also measures the controller as it was at git revision REV (its tree, plant included, unpacked
to a temporary directory by `git archive`), in the same run: the ticks are split into rounds that alternate
between the two trees (child processes, one tree each), so both see the same machine load.

Also measured: the EKF alone (controller.ekf.Ekf.step, three measurement groups) beside filterpy's
ExtendedKalmanFilter doing one predict + update on the same 28-state model (see controller/ekf.py for why
the update is written out).
Figures go to benchmarks/out/ (run_all: docs/benchmarks.md) under "## Controller tick".

Reproduce: .venv/bin/python benchmarks/bench_controller.py --before 174f4d1     (--ticks 10000, --cpu 1)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# a child process measures the tree given by --root (this script's own tree by default)
_root = Path(sys.argv[sys.argv.index("--root") + 1]) if "--root" in sys.argv else ROOT
sys.path.insert(0, str(_root))

import numpy as np  # noqa: E402
from benchout import row, save  # noqa: E402

HEADING = "## Controller tick"
CMD_BASE = ".venv/bin/python benchmarks/bench_controller.py"
EKF_IDEAL = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}
CASES = [
    ("adaptive GSTA (Table 7.2) + EKF + SRMTP (2.13) + allocation",
     {"law": "gsta_adaptive", "preset": "table_7_2", "reference": "srmtp", "ekf": EKF_IDEAL}),
    ("adaptive GSTA (Table 6.1) + EKF + allocation, surface (6.43)",
     {"law": "gsta_adaptive", "preset": "table_6_1", "gains": {"k1_0": [10.0] * 6 + [5.0] * 8},
      "ekf": EKF_IDEAL}),
]  # fmt: skip


MODES = {  # name: (sleep before each tick [us], SCHED_FIFO priority, description)
    "busy": (0.0, 0, "ticks back to back, ordinary scheduling (descheduled whenever another process runs)"),
    "paced": (
        1000.0,
        10,
        "a 1 ms wait before each tick and SCHED_FIFO 10, as the node runs in real time "
        "(it sleeps until its inputs arrive; bus.realtime_priority = 10)",
    ),
}


def loop(config_map: dict, ticks: int, sleep_s: float = 0.0):
    """(controller wall, plant wall, controller CPU, plant CPU) per tick [us], first 200 ticks dropped.
    sleep_s > 0: sleep that long before each tick, as the node does waiting for its inputs (the tick then
    starts on a wake-up, which is how the scheduler sees the rig's controller; 0: a busy loop)."""
    import vehicle
    from controller.allocation import thrust_to_command
    from controller.config import ControllerConfig
    from controller.core import Controller, Measurements
    from controller.references import Schedule, shape_joints
    from plant_emulator import Plant, PlantConfig

    config = ControllerConfig.from_mapping(config_map)
    q = shape_joints("c_shape", 8, math.radians(55.0))
    sched = Schedule.constant([0.05, 0.0, -0.98], np.radians([0.0, 0.0, 3.0]), q)
    desc = vehicle.eelume_2020()
    ctrl = Controller(desc, config, sched)
    plant = Plant(desc, PlantConfig.profile("ideal"))
    plant.reset(position=(0.0, 0.0, -1.0), quaternion=(0, 0, 0, 1.0), q=q)
    s = plant.state
    ctrl.reset(np.concatenate([s.position, s.quaternion, s.q]))
    dt = 0.01
    n = ticks + 200
    t_ctrl, t_plant, c_ctrl, c_plant = (np.empty(n) for _ in range(4))
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for k in range(n):
        s = plant.state
        meas = Measurements(s.quaternion, s.q, s.position)
        if sleep_s > 0.0:
            time.sleep(sleep_s)
        t0, c0 = wall(), cpu()
        out = ctrl.tick(k * dt, dt, meas)
        t1, c1 = wall(), cpu()
        plant.step(thrust_to_command(out.thrust, ctrl.f_max), out.joint_torque, dt)
        t2, c2 = wall(), cpu()
        t_ctrl[k], t_plant[k], c_ctrl[k], c_plant[k] = t1 - t0, t2 - t1, c1 - c0, c2 - c1
    w = slice(200, None)  # drop warm-up
    return [(a[w] / 1e3).tolist() for a in (t_ctrl, t_plant, c_ctrl, c_plant)]


def ekf_compare(n: int):
    """Our Ekf.step vs filterpy's ExtendedKalmanFilter (same F, Q, H, R; 28 states, 14 measurements)."""
    from filterpy.kalman import ExtendedKalmanFilter

    from controller.ekf import Ekf

    rng = np.random.default_rng(0)
    ekf = Ekf()
    x0 = np.r_[0, 0, -1.0, 0, 0, 0, 1.0, np.zeros(8)]
    ekf.reset(x0)
    ours = np.empty(n)
    for i in range(n):
        z = x0 + np.r_[rng.normal(0, 1e-3, 3), np.zeros(4), rng.normal(0, 1e-3, 8)]
        t0 = time.perf_counter_ns()
        ekf.step(0.01, z[:3], 0.0, z[3:7], z[7:])
        ours[i] = time.perf_counter_ns() - t0
    f = ExtendedKalmanFilter(dim_x=28, dim_z=14)
    f.P, f.R = ekf.P.copy(), np.diag(np.r_[np.full(3, 1e-6), np.full(3, 1e-6), np.full(8, 1e-6)])
    F = np.eye(28)
    F[0:3, 14:17] = F[3:6, 17:20] = 0.01 * np.eye(3)
    F[6:14, 20:28] = 0.01 * np.eye(8)
    f.F, f.Q = F, ekf._Q(0.01, np.eye(3))
    H = np.zeros((14, 28))
    H[:, :14] = np.eye(14)
    theirs = np.empty(n)
    for i in range(n):
        z = rng.normal(0, 1e-3, 14)
        t0 = time.perf_counter_ns()
        f.predict()
        f.update(z, lambda x: H, lambda x: H @ x)
        theirs[i] = time.perf_counter_ns() - t0
    return ours[100:] / 1e3, theirs[100:] / 1e3


def pct(a):
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def child(root: Path, case: int, ticks: int, cpu: int, sleep_us: float, fifo: int) -> list:
    """One round of one case in a fresh process on tree `root` (so two trees never share an import)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(case), "--root", str(root),
           "--ticks", str(ticks), "--cpu", str(cpu), "--sleep-us", str(sleep_us),
           "--fifo", str(fifo)]  # fmt: skip
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=str(root)).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=10000)
    ap.add_argument("--rounds", type=int, default=4, help="alternating rounds per case (ticks split among)")
    ap.add_argument("--cpu", type=int, default=1, help="the core to pin to (-1: no pinning)")
    ap.add_argument("--before", metavar="REV", help="also measure the controller at git revision REV")
    ap.add_argument("--modes", default="busy,paced", help="comma list of " + ", ".join(MODES))
    ap.add_argument("--sleep-us", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--fifo", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--root", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cpu >= 0:
        os.sched_setaffinity(0, {args.cpu})
    if args.child is not None:
        if args.fifo > 0:  # as the node runs in real time (bus.clock.realtime_scheduling)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
        print(json.dumps(loop(CASES[args.child][1], args.ticks, args.sleep_us * 1e-6)))
        return 0
    trees = [("after", ROOT)]
    tmp = None
    if args.before:
        tmp = tempfile.TemporaryDirectory(prefix="bench_controller_")
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.before], check=True,
                                 capture_output=True).stdout  # fmt: skip
        subprocess.run(["tar", "-x", "-C", tmp.name], input=archive, check=True)
        trees.insert(0, (f"before ({args.before})", Path(tmp.name)))
    per_round = max(1, args.ticks // args.rounds)
    modes = [m for m in args.modes.split(",") if m]
    for m in modes:
        if m not in MODES:
            raise SystemExit(f"--modes: unknown {m!r} (valid: {', '.join(MODES)})")
    results = {}  # (mode, case, tree label) -> 4 lists
    for mode in modes:
        sleep_us, fifo, _ = MODES[mode]
        for ci in range(len(CASES)):
            for _ in range(args.rounds):
                for label, root in trees:
                    r = child(root, ci, per_round, args.cpu, sleep_us, fifo)
                    acc = results.setdefault((mode, ci, label), [[], [], [], []])
                    for a, b in zip(acc, r, strict=True):
                        a.extend(b)
    ours, theirs = ekf_compare(5000)
    load = os.getloadavg()[0]
    rows = []
    for mode in modes:
        for ci, (name, _cfg) in enumerate(CASES):
            for label, _root in trees:
                tc, tp, cc, cp = (np.array(a) for a in results[(mode, ci, label)])
                rows.append((f"{name}, {label}, {mode}", pct(tc), pct(tp), pct(cc), pct(cp)))
                print(f"{name} [{label}, {mode}]: controller wall p50 {pct(tc)[0]:.0f} p99 {pct(tc)[1]:.0f} "
                      f"us, cpu p50 {pct(cc)[0]:.0f} p99 {pct(cc)[1]:.0f} us; plant wall p50 "
                      f"{pct(tp)[0]:.0f} p99 {pct(tp)[1]:.0f} us")  # fmt: skip
    print(
        f"EKF step: ours p50 {pct(ours)[0]:.0f} us p99 {pct(ours)[1]:.0f}; "
        f"filterpy EKF p50 {pct(theirs)[0]:.0f} us p99 {pct(theirs)[1]:.0f}"
    )
    pin = f"pinned to CPU {args.cpu}" if args.cpu >= 0 else "not pinned"
    lines = [
        HEADING, "",
        f"Per tick, {per_round * args.rounds} ticks at 100 Hz per row ({args.rounds} rounds of {per_round}, "
        "first 200 of each dropped), the controller (`controller.core.Controller`, what the node runs) "
        "closing the loop around the plant (2020 robot, ideal profile, C-shape at 55 deg moving to a "
        "5 cm / 3 deg set-point). Baseline: the plant's own step (10 ms of simulated time) timed in the same "
        f"process. One core ({pin}) of the 2 shared with the rest of the team's work (1-min load average "
        f"at the end: {load:.1f}). The bar is wall-clock p99 <= 1 ms; wall time includes being "
        "descheduled, the thread's CPU time (`time.thread_time_ns`) does not. "
        + (f"\"before\" is the controller at {args.before} (its whole tree), measured in the same run in "
           "rounds alternating with \"after\" (this tree). " if args.before else "")
        + "Modes: " + "; ".join(f"{m}: {MODES[m][2]}" for m in modes)
        + f". Reproduce: `{CMD_BASE}{' --before ' + args.before if args.before else ''}`.", "",
        "| tick | wall p50 [µs] | wall p99 [µs] | CPU p50 [µs] | CPU p99 [µs] | plant wall p50 [µs] | "
        "wall p50 / plant | wall p99 / plant | wall p99 <= 1 ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name, (w50, w99), (pw50, pw99), (c50, c99), _ in rows:
        lines.append(f"| {name} | {w50:.0f} | {w99:.0f} | {c50:.0f} | {c99:.0f} | {pw50:.0f} | "
                     f"{w50 / pw50:.2f} | {w99 / pw99:.2f} | {'yes' if w99 <= 1000 else 'no'} |")  # fmt: skip
    lines += [
        "",
        "EKF alone (`Ekf.step`: predict + gated orientation, joints and position update), 5000 steps, "
        "beside filterpy's `ExtendedKalmanFilter` doing one predict + one 14-row update on the same "
        "28-state model:",
        "",
        "| filter | p50 [µs] | p99 [µs] | p50 / filterpy p50 |",
        "|---|---|---|---|",
        f"| filterpy ExtendedKalmanFilter (baseline) | {pct(theirs)[0]:.0f} | {pct(theirs)[1]:.0f} | 1.00 |",
        f"| controller.ekf.Ekf.step | {pct(ours)[0]:.0f} | {pct(ours)[1]:.0f} | "
        f"{pct(ours)[0] / pct(theirs)[0]:.2f} |",
    ]  # fmt: skip
    text = "\n".join(lines) + "\n"
    print(text)
    print("reproduce:", CMD_BASE + (f" --before {args.before}" if args.before else ""))
    if not args.no_write:
        results_rows = [
            row(
                f"controller tick p99 ({name})",
                w99,
                "µs",
                "the plant step p99",
                pw99,
                "p99 ≤ 1000 µs",
                CMD_BASE,
            )
            for name, (_w50, w99), (_pw50, pw99), _c, _ in rows
        ]
        save(__file__, HEADING, text, results_rows)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
