"""The supervisor and scripted process faults (issue 11), real `ops run` processes: in real time a hung node
(SIGSTOP, the `pause` fault) is found by the silence of its output topic, named, and the run stopped
(on_failure = "stop") or continued and marked degraded; a killed node with on_failure = "continue" leaves a
run that goes on (the driver's watchdog zeroes thrust), with restart = true the node rejoins; in lockstep a
pause stops sim time for its wall duration, even past the stall timeout."""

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


def _run(tmp_path, faults: str, *extra, mode="realtime", duration=6):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--mode",
            mode,
            "--duration",
            str(duration),
            "--out",
            str(tmp_path),
            "--no-report",
            "--quiet",
            "--set",
            f"faults.events={faults}",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    run_dir = Path(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else None
    status = json.loads((run_dir / "status.json").read_text()) if run_dir else {}
    return r, run_dir, status


def test_a_hung_controller_is_named_and_the_run_stopped(tmp_path):
    r, _, status = _run(tmp_path, '[{kind = "pause", node = "controller", at_s = 2.0, duration_s = 5.0}]')
    assert r.returncode == 1, r.stderr[-2000:]
    assert (
        status["failed_node"] == "controller"
        and "controller hung: no controller/telemetry" in status["reason"]
    )
    assert status["sim_time_s"] < 2.0 + 5.0  # found while it was still stopped, not after


def test_a_killed_controller_with_continue_leaves_a_degraded_run_with_zero_thrust(tmp_path):
    r, run_dir, status = _run(
        tmp_path, '[{kind = "kill", node = "controller", at_s = 2.0, on_failure = "continue"}]'
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert status["ok"] and status["status"] == "degraded" and "DEGRADED" in r.stderr
    assert status["exit_codes"]["controller"] == -9 and status["sim_time_s"] >= 6.0 - 0.05
    log = an.read_mcap(run_dir / "run.mcap")
    cmds = an._by_tick(log.get("driver/command"))
    t0 = an.start_ns(log)
    t = (an._stamps(cmds) - t0) * 1e-9
    wd = np.array([c["watchdog"] for c in cmds])
    assert not wd[(t > 0.5) & (t < 1.9)].any() and wd[t > 3.0].all()
    assert all(max(map(abs, c["thruster_command"])) == 0.0 for c, w in zip(cmds, wd, strict=True) if w)


def test_a_killed_controller_restarts_and_rejoins(tmp_path):
    r, run_dir, status = _run(
        tmp_path,
        '[{kind = "kill", node = "controller", at_s = 2.0, on_failure = "continue", restart = true}]',
        duration=30,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    texts = [f["text"] for f in status["findings"]]
    assert status["status"] == "degraded" and any("controller restarted" in x for x in texts)
    assert any("controller rejoined" in x for x in texts), texts  # a new process starts in seconds here
    assert status["exit_codes"]["controller"] == 0  # the new controller ran to the end
    log = an.read_mcap(run_dir / "run.mcap")
    tel = log.get("controller/telemetry")
    t = (an._stamps(tel) - an.start_ns(log)) * 1e-9
    assert (t < 2.0).any() and (t > 3.0).any()  # before the kill and after it: the new process
    cmds = an._by_tick(log.get("driver/command"))
    wd = [c["watchdog"] for c in cmds]
    first_trip = wd.index(True)
    assert not all(wd[first_trip:])  # the driver's watchdog re-armed: the new controller's commands arrived


def test_a_lockstep_pause_stops_sim_time_for_its_wall_duration(tmp_path):
    r, run_dir, status = _run(
        tmp_path,
        '[{kind = "pause", node = "controller", at_s = 1.0, duration_s = 6.0}]',
        mode="lockstep",
        duration=4,
    )
    assert r.returncode == 0, r.stderr[-2000:]  # longer than the 5 s stall timeout: not a stall
    from ops.mcapfile import scan

    clock = sorted(  # the recorder's receive instants (publish_time; log_time is the sim stamp)
        m.publish_time for ch, m in scan(run_dir / "run.mcap").messages if ch and ch.topic.endswith("/clock")
    )
    gaps = np.diff(clock) * 1e-9
    assert gaps.max() >= 6.0 * 0.9 and len(clock) == 401  # one wall gap of the pause; every tick there
