"""The recorder when its disk fills (issue 11), with a real file-size limit (RLIMIT_FSIZE: every write past
it fails as on a full disk, EFBIG instead of ENOSPC): it stops with a clear error naming the file (exit 3),
its file reads up to its last complete chunk, and `ops run` fails the run naming it and stops every node."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

from bus.messages import ClockTick
from ops import mcapfile
from ops.recorder import WRITE_ERROR_EXIT

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 96 * 1024


def _limit_file_size():
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def test_a_full_disk_stops_the_recorder_naming_the_file_and_the_log_reads(tmp_path):
    from bus.lifecycle import Control, Outlet
    from bus.session import env_for, launcher_configs

    hub, node = launcher_configs()
    out = tmp_path / "full.mcap"
    env = {**os.environ, **env_for(node), "PYTHONPATH": str(ROOT)}
    with Control("dfull", hub) as ctl:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "ops.recorder",
                "--run-id",
                "dfull",
                "--out",
                str(out),
                "--compression",
                "none",
                "--chunk-size",
                "8192",
            ],
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=_limit_file_size,
        )
        try:
            ctl.wait_for(["recorder"], timeout_s=20)
            time.sleep(0.3)
            outlet = Outlet(ctl.session, "dfull", "plant", ["clock"])
            k = 0
            while proc.poll() is None and k < 20000:  # ~150 B each: the limit is hit after ~650
                outlet.publish("clock", ClockTick(tick=k, sim_ns=k * 10_000_000), k * 10_000_000)
                k += 1
                if k % 200 == 0:
                    time.sleep(0.05)
            stdout, stderr = proc.communicate(timeout=20)
            outlet.close()
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
    assert proc.returncode == WRITE_ERROR_EXIT, (stdout, stderr)
    assert f"cannot write {out}" in stderr and "File too large" in stderr
    assert out.stat().st_size <= LIMIT
    found = mcapfile.scan(out)
    ticks = [json.loads(m.data)["tick"] for _, m in found.messages]
    assert len(ticks) > 100 and ticks == list(range(len(ticks)))  # a clean prefix, up to the last chunk
    assert not found.damage


def test_ops_run_fails_naming_the_recorders_file_when_the_disk_fills(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--duration",
            "30",
            "--out",
            str(tmp_path),
            "--no-report",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=240,
        cwd=ROOT,
        preexec_fn=_limit_file_size,
    )
    assert r.returncode == 1, r.stderr[-2000:]
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    status = json.loads((run_dir / "status.json").read_text())
    assert status["failed_node"] == "recorder" and str(run_dir / "run.mcap") in status["reason"]
    assert status["sim_time_s"] < 30  # stopped, not run to the end
    assert all(rc is not None for rc in status["exit_codes"].values())  # every node stopped
    assert mcapfile.scan(run_dir / "run.mcap").messages
