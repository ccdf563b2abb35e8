"""Plant step and controller tick of this tree against a baseline commit, timed in the same run, interleaved.

The baseline (default 8d7a9c5) is checked out into a temporary git worktree (``git worktree add --detach``,
removed at the end). Every measurement is a child process with PYTHONPATH set to one tree (the child checks
that it imported that tree's packages); the trees alternate within each round (the order flips every round),
so both see the same machine load, and each figure is the median over the rounds of that round's statistic.

Figures (docs/performance.md says where the time goes):
- plant step: ``Plant.step`` of inspection_2020's plant (2020 robot, ideal profile, RKMK4 at 10 ms), the robot
  in the C-shape moving under constant thruster commands and joint torques; CPU time per step, p50.
  Bar: >= 1.5x faster than the baseline.
- controller tick: ``controller.core.Controller.tick``, adaptive GSTA (Table 7.2) + EKF + SRMTP (2.13) +
  allocation, closing the loop around the plant (C-shape at 55 deg to a 5 cm / 3 deg set-point); CPU time
  per tick, p50 and p99. Bar: >= 2x faster. Also shown (no bar): inspection_2020's own controller (Table 6.1,
  surface (6.43), no SRMTP).
- with ``--rig``: the lockstep rig (five processes on Zenoh, command_delay_ticks = 0) on inspection_2020,
  ``--rig-duration`` s of sim time: real-time factor between the recorder's first and last clock tick.
  No bar.

CPU time (``time.thread_time_ns``) is the figure because the machine is shared: wall time includes being
descheduled by other work, which says nothing about the code; wall-clock p50/p99 are written beside it.

Writes benchmarks/out/bench_speed.json: {"figures": [{figure, value, baseline, ratio, bar, unit, command}],
...}. Reproduce: ``python benchmarks/bench_speed.py [--rounds 5] [--rig]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out" / "bench_speed.json"
BASELINE = "8d7a9c5"
EKF_IDEAL = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}
CONTROLLERS = {
    "srmtp": {"law": "gsta_adaptive", "preset": "table_7_2", "reference": "srmtp", "ekf": EKF_IDEAL},
    "inspection": {"law": "gsta_adaptive", "preset": "table_6_1", "observer": "ekf"},
}


# --------------------------------------------------------------------------------------------- children


def _check_tree(root: str) -> None:
    import vehicle

    where = Path(vehicle.__file__).resolve()
    if Path(root).resolve() not in where.parents:
        raise SystemExit(f"bench_speed child: imported vehicle from {where}, not from the tree {root}")


def child_plant(steps: int) -> dict:
    """CPU and wall ns per Plant.step of inspection_2020's plant, first 50 steps dropped."""
    import numpy as np

    import vehicle
    from ops import scenario
    from plant_emulator import Plant, PlantConfig

    sc = scenario.load("inspection_2020").resolved()
    veh = sc["vehicle"]
    plant = Plant(vehicle.by_name(veh["model"], veh["base_link"]), PlantConfig.from_mapping(sc["plant"]))
    q = np.radians([55.0, 0, 55.0, 0, 55.0, 0, 55.0, 0])
    zeta = np.r_[0.2, 0.1, -0.1, 0.05, 0.1, -0.1, np.full(8, 0.1)]
    plant.reset(position=(0.0, 0.0, -1.0), q=q, zeta=zeta)
    u, tau = np.linspace(-40.0, 40.0, plant.m), np.linspace(-2.0, 2.0, 8)
    cpu, wall = time.thread_time_ns, time.perf_counter_ns
    c, w = [], []
    for k in range(steps + 50):
        w0, c0 = wall(), cpu()
        plant.step(u, tau, 0.01)
        c1, w1 = cpu(), wall()
        if k >= 50:
            c.append(c1 - c0)
            w.append(w1 - w0)
    return {"cpu": c, "wall": w, "end": plant.state.x.tolist()}


def child_controller(case: str, ticks: int) -> dict:
    """CPU and wall ns per Controller.tick, closed loop around the plant, first 200 ticks dropped."""
    import math

    import numpy as np

    import vehicle
    from controller.allocation import thrust_to_command
    from controller.config import ControllerConfig
    from controller.core import Controller, Measurements
    from controller.references import Schedule, shape_joints
    from plant_emulator import Plant, PlantConfig

    config = ControllerConfig.from_mapping(CONTROLLERS[case])
    q = shape_joints("c_shape", 8, math.radians(55.0))
    sched = Schedule.constant([0.05, 0.0, -0.98], np.radians([0.0, 0.0, 3.0]), q)
    desc = vehicle.eelume_2020()
    ctrl = Controller(desc, config, sched)
    plant = Plant(desc, PlantConfig.profile("ideal"))
    plant.reset(position=(0.0, 0.0, -1.0), quaternion=(0, 0, 0, 1.0), q=q)
    s = plant.state
    ctrl.reset(np.concatenate([s.position, s.quaternion, s.q]))
    cpu, wall = time.thread_time_ns, time.perf_counter_ns
    c, w = [], []
    dt = 0.01
    for k in range(ticks + 200):
        s = plant.state
        meas = Measurements(s.quaternion, s.q, s.position)
        w0, c0 = wall(), cpu()
        out = ctrl.tick(k * dt, dt, meas)
        c1, w1 = cpu(), wall()
        plant.step(thrust_to_command(out.thrust, ctrl.f_max), out.joint_torque, dt)
        if k >= 200:
            c.append(c1 - c0)
            w.append(w1 - w0)
    return {"cpu": c, "wall": w, "end": plant.state.x.tolist()}


def child_stages(ticks: int) -> dict:
    """Mean CPU µs per tick of each stage (the same functions exist in both trees): the controller's
    (adaptive GSTA + EKF + SRMTP + allocation) and the plant's, in the closed loop of child_controller. Each
    stage is timed by a wrapper around its function (a wrapper's own cost, ~0.3 µs, falls on both trees)."""
    import math

    import numpy as np

    import plant_emulator.plant as plant_module
    import vehicle
    from controller import core
    from controller.allocation import thrust_to_command
    from controller.config import ControllerConfig
    from controller.core import Controller, Measurements
    from controller.references import Schedule, shape_joints
    from plant_emulator import Plant, PlantConfig

    config = ControllerConfig.from_mapping(CONTROLLERS["srmtp"])
    q = shape_joints("c_shape", 8, math.radians(55.0))
    sched = Schedule.constant([0.05, 0.0, -0.98], np.radians([0.0, 0.0, 3.0]), q)
    desc = vehicle.eelume_2020()
    ctrl = Controller(desc, config, sched)
    plant = Plant(desc, PlantConfig.profile("ideal"))
    plant.reset(position=(0.0, 0.0, -1.0), quaternion=(0, 0, 0, 1.0), q=q)
    s = plant.state
    ctrl.reset(np.concatenate([s.position, s.quaternion, s.q]))
    acc: dict = {}
    clock = time.thread_time_ns

    def wrap(owner, name, label):
        f = getattr(owner, name)

        def timed(*a, **k):
            t0 = clock()
            r = f(*a, **k)
            acc[label] = acc.get(label, 0) + clock() - t0
            return r

        setattr(owner, name, timed)

    for owner, name, label in (
        (ctrl.ekf, "predict", "controller: EKF time update (2.6)"),
        (ctrl.ekf, "update", "controller: EKF measurement update"),
        (ctrl, "_kinematics", "controller: kinematics (B(q), end Jacobians and poses)"),
        (ctrl, "_sample", "controller: reference filter"),
        (ctrl, "_tasks", "controller: SRMTP task errors (2.13)"),
        (core, "srmtp", "controller: SRMTP reference velocity (7.6)"),
        (core, "tracking_error", "controller: tracking error (2.9)"),
        (ctrl.law, "update", "controller: adaptive GSTA law (6.7)-(6.9), (6.51)"),
        (core, "allocate", "controller: thrust allocation (2.2)"),
        (ctrl, "tick", "controller: whole tick"),
        (plant_module, "terms_pin", "plant: M, h of the right-hand side (4 per step)"),
        (plant_module, "solve_spd", "plant: the 14x14 solves"),
        (plant, "step", "plant: whole step"),
    ):  # fmt: skip
        wrap(owner, name, label)
    dt = 0.01
    for k in range(ticks + 200):
        if k == 200:
            acc.clear()
        s = plant.state
        out = ctrl.tick(k * dt, dt, Measurements(s.quaternion, s.q, s.position))
        plant.step(thrust_to_command(out.thrust, ctrl.f_max), out.joint_torque, dt)
    return {k: v / ticks / 1e3 for k, v in acc.items()}


def child_rig(root: str, duration_s: float) -> dict:
    """One lockstep `ops run` of inspection_2020 (as tests/rig_helpers.launch makes it): real-time factor."""
    sys.path.insert(0, str(Path(root) / "tests"))
    from rig_helpers import launch, load

    with tempfile.TemporaryDirectory(prefix="bench_speed_rig_") as tmp:
        run = launch(load("inspection_2020", scenario__duration_s=duration_s,
                          scenario__command_delay_ticks=0), Path(tmp))  # fmt: skip
        if not run.outcome.ok:
            raise SystemExit(f"the rig run failed: {run.explain()}")
        clock = [r.log_ns for r in run.log.by_suffix["clock"]]
        sim = (len(clock) - 1) / run.resolved["rates"]["controller_hz"]
        return {"rtf": sim / ((clock[-1] - clock[0]) * 1e-9), "ticks": len(clock)}


# ------------------------------------------------------------------------------------------------ parent


def run_child(root: Path, what: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", *what, "--root", str(root)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=str(root), env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def pct(a: list[float], q: float) -> float:
    s = sorted(a)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help="the commit to measure against")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=400, help="plant steps per round and tree")
    ap.add_argument("--ticks", type=int, default=1500, help="controller ticks per round and tree")
    ap.add_argument("--rig", action="store_true", help="also the lockstep rig's real-time factor")
    ap.add_argument("--rig-duration", type=float, default=10.0, help="sim time of each rig run [s]")
    ap.add_argument("--rig-rounds", type=int, default=1)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--root", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _check_tree(args.root)
        kind = args.child[0]
        if kind == "plant":
            r = child_plant(int(args.child[1]))
        elif kind == "controller":
            r = child_controller(args.child[1], int(args.child[2]))
        elif kind == "stages":
            r = child_stages(int(args.child[1]))
        else:
            r = child_rig(args.root, float(args.child[1]))
        print(json.dumps(r))
        return 0

    command = "python benchmarks/bench_speed.py" + "".join(
        f" --{k} {v}" for k, v, d in (("rounds", args.rounds, 5), ("baseline", args.baseline, BASELINE))
        if v != d) + (" --rig" if args.rig else "")  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix="bench_speed_"))
    base = tmp / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
                   check=True, capture_output=True)  # fmt: skip
    trees = {"baseline": base, "this": ROOT}
    samples: dict = {}  # (item, clock, percentile, tree) -> list of per-round statistics
    stages: dict = {}  # (stage, tree) -> list of per-round mean CPU µs per tick
    end_diff: dict = {}  # item -> largest difference of the two trees' end states
    load0 = os.getloadavg()[0]
    t_start = time.time()
    try:
        items = [("plant", ["plant", str(args.steps)])] + [
            (f"controller_{c}", ["controller", c, str(args.ticks)]) for c in CONTROLLERS
        ]
        for rnd in range(args.rounds):
            order = list(trees.items()) if rnd % 2 == 0 else list(reversed(trees.items()))
            for item, what in items:
                ends = []
                for label, root in order:
                    r = run_child(root, what)
                    ends.append(r["end"])
                    for clock in ("cpu", "wall"):
                        for q in (50, 99):
                            samples.setdefault((item, clock, q, label), []).append(pct(r[clock], q) / 1e3)
                # both trees ran the same motion: their end states agree (docs/performance.md's tolerance)
                diff = max(abs(a - b) for a, b in zip(*ends, strict=True))
                end_diff[item] = max(end_diff.get(item, 0.0), diff)
                if diff > 1e-6:
                    print(f"warning: {item}: the two trees' end states differ by {diff:.3g}", flush=True)
            for label, root in order:
                for stage, us in run_child(root, ["stages", str(args.ticks)]).items():
                    stages.setdefault((stage, label), []).append(us)
            print(
                f"round {rnd + 1}/{args.rounds}: "
                + ", ".join(
                    f"{item} cpu p50 {samples[(item, 'cpu', 50, 'baseline')][-1]:.0f} -> "
                    f"{samples[(item, 'cpu', 50, 'this')][-1]:.0f} us"
                    for item, _ in items
                ),
                flush=True,
            )
        rig = {}
        if args.rig:
            for rnd in range(args.rig_rounds):
                order = list(trees.items()) if rnd % 2 == 0 else list(reversed(trees.items()))
                for label, root in order:
                    rig.setdefault(label, []).append(run_child(root, ["rig", str(args.rig_duration)])["rtf"])
                print(
                    f"rig round {rnd + 1}: " + ", ".join(f"{k} {v[-1]:.2f}x" for k, v in rig.items()),
                    flush=True,
                )
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False,
                       capture_output=True)  # fmt: skip
        subprocess.run(["rm", "-rf", str(tmp)], check=False)

    med = {k: statistics.median(v) for k, v in samples.items()}
    bars = {("plant", 50): 1.5, ("controller_srmtp", 50): 2.0, ("controller_srmtp", 99): 2.0}
    names = {
        "plant": "plant step (inspection_2020, RKMK4 10 ms)",
        "controller_srmtp": "controller tick (adaptive GSTA + EKF + SRMTP + allocation)",
        "controller_inspection": "controller tick (inspection_2020: adaptive GSTA 6.1 + EKF + allocation)",
    }
    figures = []
    for item, _ in items:
        for clock in ("cpu", "wall"):
            for q in (50, 99):
                if item == "plant" and q == 99 and clock == "wall":
                    continue
                b, t = med[(item, clock, q, "baseline")], med[(item, clock, q, "this")]
                bar = bars.get((item, q)) if clock == "cpu" else None
                figures.append(
                    {
                        "figure": f"{names[item]}, {clock} p{q}",
                        "value": round(t, 1),
                        "baseline": round(b, 1),
                        "ratio": round(b / t, 3),
                        "unit": "us",
                        "bar": None if bar is None else f"ratio >= {bar:g}",
                        "met": None if bar is None else b / t >= bar,
                        "command": command,
                    }
                )
    if args.rig:
        b, t = statistics.median(rig["baseline"]), statistics.median(rig["this"])
        figures.append({"figure": f"lockstep rig real-time factor (inspection_2020, d = 0, "
                                  f"{args.rig_duration:g} s sim)", "value": round(t, 2),
                        "baseline": round(b, 2),
                        "ratio": round(t / b, 3), "unit": "x real time", "bar": None, "met": None,
                        "command": command})  # fmt: skip
    doc = {"benchmark": "bench_speed", "baseline_commit": args.baseline, "rounds": args.rounds,
           "date": time.strftime("%Y-%m-%d", time.gmtime(t_start)), "machine": os.uname().nodename,
           "cpus": os.cpu_count(), "load_average_start": round(load0, 2),
           "load_average_end": round(os.getloadavg()[0], 2), "figures": figures,
           "end_state_difference": {k: float(f"{v:.3g}") for k, v in end_diff.items()},
           "stages_cpu_us": [{"stage": st, "baseline": round(statistics.median(stages[(st, "baseline")]), 1),
                              "this": round(statistics.median(stages[(st, "this")]), 1)}
                             for st in dict.fromkeys(k[0] for k in stages)]}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    w = max(len(f["figure"]) for f in figures)
    for f in figures:
        print(
            f"{f['figure']:<{w}}  {f['baseline']:>8} -> {f['value']:>8} {f['unit']}  ratio {f['ratio']:.2f}"
            + (f"  (bar {f['bar']}: {'met' if f['met'] else 'MISSED'})" if f["bar"] else "")
        )
    for st in doc["stages_cpu_us"]:
        print(f"  {st['stage']:<60} {st['baseline']:>8} -> {st['this']:>8} us per tick")
    print(f"end states of the two trees agree within {doc['end_state_difference']}")
    print(f"wrote {args.out}; reproduce: {command}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
