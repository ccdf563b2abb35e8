"""The thrusters' own timeout (issue 11), real processes in real time: the driver is paused (SIGSTOP, the
launcher's `pause` fault) for 2 s; with the plant's `command_timeout_s` (default 0.5 s) the thrust goes to
zero while no driver command arrives and returns after; with it off (0) the plant applies the last command for
the whole pause - the second path that shows the timeout is what acted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ops import analysis as an

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow
PAUSE = '[{kind = "pause", node = "thruster_driver", at_s = 2.0, duration_s = 2.0, on_failure = "continue"}]'


def _run(tmp_path, timeout_s):
    out = tmp_path / f"t{timeout_s}"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--mode",
            "realtime",
            "--duration",
            "6",
            "--out",
            str(out),
            "--no-report",
            "--quiet",
            "--set",
            f"faults.events={PAUSE}",
            "--set",
            f"plant.command_timeout_s={timeout_s}",
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    log = an.read_mcap(run_dir / "run.mcap")
    truth = an._by_tick(log.get("plant/truth"))
    events = [e for e in log.get("ops/events") if e.get("kind") == "fault"]
    t_fault = events[0]["header"]["stamp_ns"]  # the launcher's announcement, as it sends SIGSTOP
    t = (an._stamps(truth) - t_fault) * 1e-9
    thrust = np.abs(an._stack(truth, "thrust")).max(axis=1)
    status = json.loads((run_dir / "status.json").read_text())
    assert status["status"] == "degraded" and any(
        "thruster_driver hung" in f["text"] for f in status["findings"]
    )
    return t, thrust, (run_dir / "logs" / "plant_emulator.log").read_text()


def test_thrust_goes_to_zero_when_driver_commands_stop(tmp_path):
    t, thrust, plant_log = _run(tmp_path, 0.5)
    before = thrust[(t > -1.5) & (t < 0.0)]
    during = thrust[(t > 1.0) & (t < 1.9)]  # well after the 0.5 s timeout, before the 2 s pause ends
    after = thrust[t > 3.0]
    assert before.max() > 0.1
    # resumed, the driver sees a desired command 2 s old: its watchdog trips and latches (disarmed until
    # `ops arm`), so the thrust stays zero after the pause too
    assert after.size and after.max() < 1e-3 * before.max()
    assert during.max() < 1e-3 * before.max(), (during.max(), before.max())
    assert "no driver/command for" in plant_log and '"command_timeouts": 1' in plant_log
    t0, thrust0, _ = _run(tmp_path, 0)  # timeout off: the last command is applied through the pause
    during0 = thrust0[(t0 > 1.0) & (t0 < 1.9)]
    assert during0.min() > 0.1 * thrust0[(t0 > -1.5) & (t0 < 0.0)].max()
