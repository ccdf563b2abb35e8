"""Observers never stall the loop (issue 11), a real real-time `ops run`: the recorder is stopped (SIGSTOP,
the launcher's `pause` fault) for 22 s - far longer than the transport's buffers held when every put blocked
(the chain then stalled after about 7 s: the plant's put waited for the stopped recorder) - and the run goes
to its end: the real-time publishers put with congestion control DROP, so the stopped recorder loses messages
instead of holding the chain. The log shows the hole (sequence gaps, the recorder's counts), and the run is
degraded, not completed. Deadline misses against a baseline are a benchmark (benchmarks/bench_faults.py).
On the peer mesh (`bus.access_control = false`): through the access-control router a stopped recorder still
stalls the chain (docs/ARCHITECTURE.md, known limits)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ops import analysis as an
from ops.recorder import read_summary

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def test_a_stopped_recorder_loses_messages_not_the_loop(tmp_path):
    pause = '[{kind = "pause", node = "recorder", at_s = 3.0, duration_s = 22.0}]'
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--mode",
            "realtime",
            "--duration",
            "30",
            "--out",
            str(tmp_path),
            "--quiet",
            "--set",
            f"faults.events={pause}",
            "--set",
            "scenario.hang_timeout_s=3.0",
            "--set",
            "bus.access_control=false",
        ],  # a loaded host's hiccups are not the point; the peer mesh (docs/ARCHITECTURE.md known limits)
        capture_output=True,
        text=True,
        timeout=400,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    status = json.loads((run_dir / "status.json").read_text())
    assert status["ok"] and status["sim_time_s"] >= 30.0 - 0.05  # the loop ran to its end, nobody hung
    assert status["status"] == "degraded"
    holes = [f for f in status["findings"] if f["kind"] == "log_holes"]
    assert holes and 3.0 < holes[0]["first_s"] < 30.0, status["findings"]
    ticks = sorted(m["tick"] for m in an.read_mcap(run_dir / "run.mcap").get("clock"))
    missing = sorted(set(range(ticks[0], ticks[-1] + 1)) - set(ticks))
    assert len(missing) > 500 and ticks[-1] >= 2990  # a hole of seconds, and the end recorded again
    summary = read_summary(run_dir / "run.mcap")
    assert summary["topics"]["clock"]["gaps"] == len(missing)  # the recorder counted what it lost
