"""How fast the rig reacts to a dead process: the timing bars the tests leave to the benchmarks (issue 4).

- watchdog: the rig in real time (lab profiles, watchdog timeout 50 ms); the controller is SIGKILLed once
  the loop runs; the figure is the time from the kill to the driver's first zero-thrust command (flagged as
  the watchdog's). Bar: 100 ms. Baseline, same run: the watchdog timeout plus the driver's tick period as
  measured before the kill (the delay the design allows: the age passes the timeout, the next tick sees it).
- kill to end: ``ops run`` (lockstep, 600 s) with the mocap bridge SIGKILLed mid-run; the figure is the
  wall time from the kill to the launcher's exit. Bar: 2 s. Baseline, same run: the same run stopped by
  Ctrl-C (SIGINT) instead, the launcher's ordinary stop path.

Reproduce: .venv/bin/python benchmarks/bench_failover.py [--rounds 3] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from benchout import row, save

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
HEADING = "## Failover"
CMD = ".venv/bin/python benchmarks/bench_failover.py"
WATCHDOG_S = 0.05


def watchdog_round(out_dir: Path) -> tuple[float, float]:
    """(kill -> first watchdog zero command [s], timeout + the driver's median tick period [s])."""
    from rig_helpers import ManualRig, load

    from bus.lifecycle import PassiveSubscriber

    sc = load(
        "inspection_2020_short",
        scenario__mode="realtime",
        scenario__duration_s=6.0,
        plant__profile="lab",
        mocap__profile="lab",
        driver__watchdog_timeout_s=WATCHDOG_S,
    )
    with ManualRig(sc, out_dir) as rig:
        sub = PassiveSubscriber(rig.ctl.session, rig.run_id, f"aiauv/{rig.run_id}/driver/command")
        rig.start()
        got: list = []
        end = time.monotonic() + 60
        while sum(b'"watchdog":false' in p for _, p, _ in got) < 100 and time.monotonic() < end:
            got += sub.drain()
            time.sleep(0.01)
        sub.close()
        kill_ns = rig.kill("controller")
        rig.wait()
        log = rig.finish()
    cmds = log.decoded("driver/command")
    before = [m.header.stamp_ns for m in cmds if m.header.stamp_ns < kill_ns]
    zero = next(m for m in cmds if m.header.stamp_ns > kill_ns and m.watchdog)
    period = float(np.median(np.diff(before))) * 1e-9
    return (zero.header.stamp_ns - kill_ns) * 1e-9, WATCHDOG_S + period


def end_round(out_dir: Path, how: str) -> float:
    """Wall time [s] from SIGKILL of the mocap bridge (how="kill") or SIGINT to ops run (how="int") to its
    exit."""
    ops = str(Path(sys.executable).with_name("ops"))
    argv = [ops, "run", "--duration", "600", "--out", str(out_dir), "--no-report", "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    end = time.monotonic() + 120
    while time.monotonic() < end and not any(p.stat().st_size > 20_000 for p in out_dir.glob("*/run.mcap")):
        time.sleep(0.1)
    t0 = time.monotonic()
    if how == "kill":
        mcap = next(out_dir.glob("*/run.mcap"))
        pid = json.loads((mcap.parent / "processes.json").read_text())["mocap_bridge"]["pid"]
        os.kill(pid, signal.SIGKILL)
    else:
        proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)
    return time.monotonic() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one round of each")
    args = ap.parse_args(argv)
    rounds = 1 if args.quick else args.rounds
    wd, bound, kill, stop = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(rounds):  # interleaved: each figure beside its baseline in every round
            a, b = watchdog_round(Path(tmp) / f"wd{i}")
            wd.append(a)
            bound.append(b)
            for how, acc in (("kill", kill), ("int", stop)):
                d = Path(tmp) / f"{how}{i}"
                d.mkdir()
                acc.append(end_round(d, how))
            print(
                f"round {i + 1}/{rounds}: watchdog {wd[-1] * 1e3:.1f} ms (allowed {bound[-1] * 1e3:.1f}), "
                f"kill to end {kill[-1]:.2f} s, Ctrl-C to end {stop[-1]:.2f} s",
                flush=True,
            )
    med = {k: float(np.median(v)) for k, v in (("wd", wd), ("bound", bound), ("kill", kill), ("stop", stop))}
    load = os.getloadavg()[0]
    detail = "\n".join(
        [
            HEADING,
            "",
            f"{rounds} interleaved rounds, medians; 1-min load average at the end {load:.1f}. Watchdog: real "
            f"time, lab profiles, timeout {WATCHDOG_S * 1e3:g} ms, controller SIGKILLed once 100 commands went "
            f"through. Kill to end: `ops run` (lockstep, 600 s), mocap bridge SIGKILLed, against Ctrl-C. "
            f"Reproduce: `{CMD}`.",
            "",
            "| figure | median | per round |",
            "|---|---|---|",
            f"| kill -> zero thrust (watchdog) | {med['wd'] * 1e3:.1f} ms | "
            f"{', '.join(f'{x * 1e3:.1f}' for x in wd)} |",
            f"| timeout + driver period (baseline) | {med['bound'] * 1e3:.1f} ms | "
            f"{', '.join(f'{x * 1e3:.1f}' for x in bound)} |",
            f"| child SIGKILL -> ops run exits | {med['kill']:.2f} s | {', '.join(f'{x:.2f}' for x in kill)} |",
            f"| Ctrl-C -> ops run exits (baseline) | {med['stop']:.2f} s | "
            f"{', '.join(f'{x:.2f}' for x in stop)} |",
            "",
        ]
    )
    print(detail)
    save(
        __file__,
        HEADING,
        detail,
        [
            row(
                "controller killed -> zero thrust from the watchdog",
                med["wd"] * 1e3,
                "ms",
                "timeout + driver period",
                med["bound"] * 1e3,
                "≤ 100 ms",
                CMD,
            ),
            row(
                "child killed -> ops run exits", med["kill"], "s", "Ctrl-C -> exit", med["stop"], "≤ 2 s", CMD
            ),
        ],
        quick=args.quick,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
