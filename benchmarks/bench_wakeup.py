"""What a blocking wait costs the work after it: one plant step right after a process wakes, against the same
step in a hot loop, measured in the same run (docs/bus.md "CPU wake-up latency").

A parent and a child process ping-pong over pipes, as the lockstep chain does over Zenoh: the child "is the
rest of the chain" (it holds the parent for `--wait-ms` of busy work, or of sleep), then the parent runs one
`Plant.step` (2020 robot, ideal profile, 10 ms) and times it. Modes of the parent's wait:

- hot loop: no wait at all (the baseline);
- block: a blocking `read` on the pipe (the process sleeps; an idle CPU halts);
- spin: a non-blocking read in a loop (the process never sleeps);
- block + CPU latency request: blocking, with `bus.clock.CpuLatencyRequest(0)` held (what every rig node
  holds while it runs), when /dev/cpu_dma_latency is writable.

Reproduce: .venv/bin/python benchmarks/bench_wakeup.py [--steps 600] [--wait-ms 1.5] [--no-doc]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from benchout import save

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
HEADING = "## Wake-up cost"


def _plant():
    import vehicle
    from plant_emulator import Plant, PlantConfig

    plant = Plant(vehicle.eelume_2020(base_link=5), PlantConfig.profile("ideal"))
    return plant, np.full(plant.m, 10.0), np.zeros(plant.n_joints)


def measure(mode: str, steps: int, wait_s: float, other: str) -> float:
    """p50 µs of a plant step after each wait of `mode` (see the module docstring)."""
    from bus.clock import CpuLatencyRequest

    plant, u, tq = _plant()
    if mode == "hot":
        res = []
        for _ in range(steps):
            a = time.perf_counter_ns()
            plant.step(u, tq, 0.01)
            res.append(time.perf_counter_ns() - a)
        return float(np.percentile(np.array(res[steps // 6 :]) / 1e3, 50))
    r1, w1 = os.pipe()
    r2, w2 = os.pipe()
    pid = os.fork()
    if pid == 0:  # the rest of the chain: holds the parent for wait_s, then releases it
        os.close(w1)
        os.close(r2)
        for _ in range(steps):
            os.read(r1, 1)
            t = time.perf_counter()
            if other == "busy":
                while time.perf_counter() - t < wait_s:
                    pass
            else:
                time.sleep(wait_s)
            os.write(w2, b"x")
        os._exit(0)
    os.close(r1)
    os.close(w2)
    req = CpuLatencyRequest(0 if mode == "block+request" else -1)
    if mode == "spin":
        os.set_blocking(r2, False)
    res = []
    try:
        for _ in range(steps):
            os.write(w1, b"x")
            while True:
                try:
                    os.read(r2, 1)
                    break
                except BlockingIOError:
                    pass
            a = time.perf_counter_ns()
            plant.step(u, tq, 0.01)
            res.append(time.perf_counter_ns() - a)
    finally:
        req.close()
        os.waitpid(pid, 0)
    return float(np.percentile(np.array(res[steps // 6 :]) / 1e3, 50))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--wait-ms", type=float, default=1.5, help="how long the other process holds the parent")
    ap.add_argument("--no-doc", action="store_true")
    args = ap.parse_args(argv)
    from bus.clock import CPU_LATENCY_DEVICE

    can_request = os.access(CPU_LATENCY_DEVICE, os.W_OK)
    modes = ["hot", "block", "spin"] + (["block+request"] if can_request else [])
    load = os.getloadavg()[0]
    rows, hot = [], measure("hot", args.steps, 0.0, "busy")
    for mode in modes[1:]:
        for other in ("busy", "sleep"):
            us = measure(mode, args.steps, args.wait_ms * 1e-3, other)
            rows.append(f"| {mode} | {other} | {us:.0f} | {us / hot:.2f} |")
            print(rows[-1], flush=True)
    cmd = ".venv/bin/python benchmarks/bench_wakeup.py"
    section = "\n".join(
        [
            HEADING,
            "",
            f"One `Plant.step` (2020, ideal, 10 ms) right after the process wakes from a wait of "
            f"{args.wait_ms:g} ms during which a second process works (busy) or sleeps, p50 of {args.steps} "
            f"steps (the first sixth dropped), against the same step in a hot loop in the same run; 2 cores, "
            f"load average {load:.1f} at the start."
            + ("" if can_request else f" ({CPU_LATENCY_DEVICE} not writable: no request row.)")
            + f" Reproduce: `{cmd}`.",
            "",
            "| the parent waits by | the other process | step p50 [µs] | / hot loop |",
            "|---|---|---|---|",
            f"| hot loop, no wait (baseline) | | {hot:.0f} | 1.00 |",
            *rows,
            "",
        ]
    )
    print(section)
    if not args.no_doc:
        save(__file__, HEADING, section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
