"""Lockstep throughput of the real plant, mocap bridge and thruster driver processes, against the bus's toy
chain measured in the same run; and the bridge's and the driver's on_tick in one process, against the floor
of building their output message.

Chain. Baseline: ``tests/toy_chain.py`` plant -> controller -> driver (three processes, trivial on_ticks).
Measured: ``python -m plant_emulator``, ``python -m mocap_bridge``, ``python -m thruster_driver`` with this
script as the controller (it answers robot/sensors + mocap/pose of tick k with a zero controller/desired k),
2020 robot, ideal profiles (the inspection_2020 scenario's) and lab profiles. Reports wall time per tick, the
real-time factor at 100 Hz, the ratio to the baseline, and each node's on_tick time (the runner's perf
counters: the chain's share).

Hot loop. `mocap_bridge.node.build` / `thruster_driver.node.build` of the inspection_2020 scenario (mocap
ideal and lab), on_tick fed decoded Truth / Desired messages wrapped as the runner does, back to back.
Baseline in the same run: a function that only copies the input into the output message (MocapPose from the
truth's pose; DriverCommand from the desired lists), the floor of any bridge or driver.

Both go to benchmarks/out/ (benchmarks/run_all: docs/benchmarks.md) under "Sensing and actuation chain".

Reproduce: .venv/bin/python benchmarks/bench_sensing_chain.py [--ticks 500]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TOY_CHAIN = str(ROOT / "tests" / "toy_chain.py")  # the bus-only baseline chain
sys.path.insert(0, str(ROOT))

from benchout import save  # noqa: E402

from bus import keys  # noqa: E402
from bus.codec import decode, encode  # noqa: E402
from bus.lifecycle import Control, Outlet, PassiveSubscriber  # noqa: E402
from bus.messages import Desired, DriverCommand, Header, MocapPose, OpsEvent, Truth  # noqa: E402
from bus.session import env_for, launcher_configs  # noqa: E402

NODES = ["plant_emulator", "mocap_bridge", "thruster_driver"]
HEADING = "## Sensing and actuation chain"


def run_baseline(ticks: int) -> float:
    run_id = f"b-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    env = {**os.environ, **env_for(node_cfg)}
    with Control(run_id, hub) as ctl:
        procs = [
            subprocess.Popen(
                [sys.executable, TOY_CHAIN, role, "--run-id", run_id, "--ticks", str(ticks)],
                env=env,
                stdout=subprocess.DEVNULL,
            )
            for role in ("plant", "controller", "driver")
        ]
        ctl.wait_for(["plant", "controller", "driver"], timeout_s=30)
        t0 = time.perf_counter()
        ctl.start(["plant", "controller", "driver"])
        for p in procs:
            p.wait(timeout=120)
        return (time.perf_counter() - t0) / ticks


def run_chain(ticks: int, tmp: Path, profile: str) -> tuple[float, dict]:
    sc = {
        "scenario": {"name": "bench", "mode": "lockstep", "duration_s": (ticks - 1) / 100.0, "seed": 1},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0, "sensors_hz": 100.0, "truth_hz": 100.0, "mocap_hz": 100.0},
        "plant": {"profile": profile},
        "mocap": {"profile": profile},
        "driver": {"armed_on_start": True},
        "reference": {"shape": "c_shape"},
    }
    path = tmp / "scenario.json"
    path.write_text(json.dumps(sc))
    run_id = f"b-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    env = {**os.environ, **env_for(node_cfg)}
    prefix = keys.run_prefix(run_id) + "/"
    perf: dict[str, dict] = {}
    with Control(run_id, hub) as ctl:
        out = Outlet(ctl.session, run_id, "controller", ["controller/desired"])
        sub = PassiveSubscriber(ctl.session, run_id)
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", n, "--scenario", str(path), "--run-id", run_id],
                env=env,
                stdout=subprocess.DEVNULL,
            )
            for n in NODES
        ]
        ctl.wait_for(NODES, timeout_s=60)
        seen: dict[str, int] = {"robot/sensors": -1, "mocap/pose": -1}
        t0 = time.perf_counter()
        ctl.start(NODES)
        k = 0
        while k < ticks:
            item = sub.get(5.0)
            if item is None:
                raise SystemExit(f"chain stalled at tick {k}")
            key, payload, _ = item
            suffix = key[len(prefix) :]
            if suffix in seen:
                seen[suffix] = max(seen[suffix], json.loads(payload)["tick"])
            elif suffix == "ops/events":
                ev = decode(OpsEvent, payload, key)
                if ev.kind == "info" and ev.text.startswith("{"):
                    perf[ev.node] = json.loads(ev.text)
            while min(seen.values()) >= k and k < ticks:
                out.publish(
                    "controller/desired",
                    Desired(tick=k, thrust=[0.0] * 12, joint_torque=[0.0] * 8, joint_reference=[0.0] * 8),
                    k * 10_000_000,
                )
                k += 1
        for p in procs:
            p.wait(timeout=60)
        wall = (time.perf_counter() - t0) / ticks
        end = time.monotonic() + 1.0
        while len(perf) < len(NODES) and time.monotonic() < end:
            item = sub.get(0.1)
            if item and item[0].endswith("ops/events"):
                ev = decode(OpsEvent, item[1], item[0])
                if ev.kind == "info" and ev.text.startswith("{"):
                    perf[ev.node] = json.loads(ev.text)
        sub.close()
        out.close()
    return wall, perf


def _truth(k: int) -> Truth:
    """Truth k as the bridge receives it (encoded, decoded): the robot drifting and rolling."""
    t = k * 0.01
    p = [0.1 * t, 0.05 * np.sin(t), -1.0 + 0.02 * t]
    q = [float(np.sin(0.15 * t)), 0.0, 0.0, float(np.cos(0.15 * t))]
    m = Truth(
        tick=k,
        position=p,
        quaternion=q,
        q=[0.0] * 8,
        v=[0.1, 0, 0],
        omega=[0.3, 0, 0],
        qdot=[0.0] * 8,
        thrust=[0.0] * 12,
        joint_torque=[0.0] * 8,
        link_position=[[p[0] + 0.6 * (i - 4), p[1], p[2]] for i in range(9)],
        link_quaternion=[q] * 9,
    )
    m.header = Header(seq=k, stamp_ns=k * 10_000_000, source="plant_emulator")
    return decode(Truth, encode(m))


def _desired(k: int) -> Desired:
    t = k * 0.01
    d = Desired(
        tick=k,
        thrust=(75.0 * np.sin(t + np.arange(12))).tolist(),
        joint_torque=(20.0 * np.cos(t + np.arange(8))).tolist(),
        joint_reference=[0.0] * 8,
    )
    d.header = Header(seq=k, stamp_ns=k * 10_000_000, source="controller")
    return decode(Desired, encode(d))


def _pose_copy(tick, t, inputs):
    m = inputs.new["plant/truth"][-1].msg
    return {
        "mocap/pose": MocapPose(
            tick=tick,
            frame=tick,
            sample_ns=m.header.stamp_ns,
            valid=True,
            position=list(m.position),
            quaternion=list(m.quaternion),
            reason="",
        )
    }


def _command_copy(tick, t, inputs):
    m = inputs.new["controller/desired"][-1].msg
    return {
        "driver/command": DriverCommand(
            tick=tick,
            thruster_command=list(m.thrust),
            joint_torque=list(m.joint_torque),
            joint_reference=list(m.joint_reference),
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )
    }


def hot_loop(n: int = 2000, rounds: int = 5) -> list[tuple[str, float, float]]:
    """(item, p50 µs, p99 µs) per on_tick, back to back in this process; the best of `rounds` rounds."""
    import copy

    import mocap_bridge.node as mocap_node
    import thruster_driver.node as driver_node
    from bus.node import Inputs, Perf, Received
    from ops import scenario

    base = scenario.load("inspection_2020").resolved()
    truths, desireds = [_truth(k) for k in range(n)], [_desired(k) for k in range(n)]

    def mocap(profile):
        sc = copy.deepcopy(base)
        sc["mocap"]["profile"] = profile
        node = mocap_node.build(sc)[0]
        node.on_start(0)
        return node.on_tick, "plant/truth", truths

    def driver():
        node = driver_node.build(copy.deepcopy(base))[0]
        node.on_start(0)
        node.driver.arm()
        return node.on_tick, "controller/desired", desireds

    items = [
        ("baseline: copy the truth's pose into a MocapPose", lambda: (_pose_copy, "plant/truth", truths)),
        ("mocap_bridge on_tick, ideal profile", lambda: mocap("ideal")),
        ("mocap_bridge on_tick, lab profile", lambda: mocap("lab")),
        (
            "baseline: copy the desired lists into a DriverCommand",
            lambda: (_command_copy, "controller/desired", desireds),
        ),
        ("thruster_driver on_tick", driver),
    ]
    rows = []
    for name, make in items:
        best = None
        for _ in range(rounds):
            on_tick, suffix, msgs = make()
            ins = [
                Inputs({}, {suffix: [Received(m, 0)], "ops/events": []}, Perf(), k)
                for k, m in enumerate(msgs)
            ]
            ts = np.empty(n)
            for k in range(n):
                t0 = time.perf_counter_ns()
                on_tick(k, k * 0.01, ins[k])
                ts[k] = time.perf_counter_ns() - t0
            p = np.percentile(ts[100:], [50, 99]) / 1e3
            best = p if best is None or p[0] < best[0] else best
        rows.append((name, float(best[0]), float(best[1])))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=500)
    ap.add_argument("--no-doc", action="store_true")
    args = ap.parse_args()
    hot = hot_loop()
    base = run_baseline(args.ticks)
    chains = {}
    with tempfile.TemporaryDirectory() as tmp:
        for profile in ("ideal", "lab"):
            chains[profile] = run_chain(args.ticks, Path(tmp), profile)
    cmd = ".venv/bin/python benchmarks/bench_sensing_chain.py" + (
        f" --ticks {args.ticks}" if args.ticks != 500 else ""
    )
    rows = [f"| `tests/toy_chain.py` toy chain (baseline) | {base * 1e3:.2f} | {0.01 / base:.1f}x | 1.00 |"]
    rows += [
        f"| plant + mocap bridge + driver, {p} profiles (+ this script as controller) | {w * 1e3:.2f} | "
        f"{0.01 / w:.1f}x | {w / base:.2f} |"
        for p, (w, _) in chains.items()
    ]
    comp = [
        f"| {n} | {p} | {perf[n].get('on_tick_p50_ns', perf[n]['compute_p50_ns']) / 1e3:.0f} | "
        f"{perf[n].get('on_tick_p99_ns', perf[n]['compute_p99_ns']) / 1e3:.0f} | "
        f"{perf[n]['compute_p50_ns'] / 1e3:.0f} |"
        for p, (_, perf) in chains.items()
        for n in NODES
        if n in perf
    ]
    hot_rows, floor = [], hot[0][1]
    for name, p50, p99 in hot:
        if name.startswith("baseline"):  # each node's rows follow their baseline
            floor = p50
        hot_rows.append(f"| {name} | {p50:.1f} | {p99:.1f} | {p50 / floor:.1f} |")
    section = "\n".join(
        [
            HEADING,
            "",
            f"Lockstep, {args.ticks} ticks at 100 Hz, 2020 robot, ideal (the inspection_2020 scenario's) and lab "
            "profiles (plant at its default step), 2 cores shared with the rest of the team's work. Reproduce: `"
            + cmd
            + "`.",
            "",
            "| chain | wall per tick [ms] | real-time factor | / baseline |",
            "|---|---|---|---|",
            *rows,
            "",
            "Per node inside the rig (the runner's perf counters; on_tick is the lockstep chain's share, compute "
            "adds after_tick):",
            "",
            "| node | profiles | on_tick p50 [µs] | on_tick p99 [µs] | compute p50 [µs] |",
            "|---|---|---|---|---|",
            *comp,
            "",
            "The bridge's and the driver's on_tick in one process, back to back (2000 ticks, best of 5 rounds), "
            "inspection_2020 scenario; baseline: only copying the input into the output message:",
            "",
            "| item | p50 [µs] | p99 [µs] | p50 / baseline |",
            "|---|---|---|---|",
            *hot_rows,
            "",
        ]
    )
    print(section)
    print(f"reproduce: {cmd}")
    if not args.no_doc:
        save(__file__, HEADING, section)


if __name__ == "__main__":
    main()
