"""`ops monitor RUN` joins a live `ops run` from outside the launcher (through the run directory's
bus.json), follows it to its stop event and leaves an .rrd that `rerun rrd verify` accepts (real processes,
real Zenoh)."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_ops_monitor import no_rerun_analytics, rrd_rows  # noqa: F401  (fixture: analytics off)

pytestmark = pytest.mark.slow
OPS = str(Path(sys.executable).with_name("ops"))


def test_monitor_attaches_to_a_live_run_by_its_directory(tmp_path):
    argv = [OPS, "run", "--mode", "realtime", "--duration", "6", "--out", str(tmp_path / "runs"),
            "--no-report", "--quiet"]
    run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 60
        while not list((tmp_path / "runs").glob("*/bus.json")) and time.monotonic() < end:
            assert run.poll() is None, run.stdout.read()
            time.sleep(0.05)
        run_dir = next((tmp_path / "runs").glob("*/bus.json")).parent
        rrd = tmp_path / "live.rrd"
        mon = subprocess.run([OPS, "monitor", str(run_dir), "--rerun", f"save={rrd}"], capture_output=True,
                             text=True, timeout=90)
        assert mon.returncode == 0, mon.stderr
        assert run.wait(timeout=60) == 0, run.stdout.read()
    finally:
        if run.poll() is None:
            run.kill()
    rows = rrd_rows(rrd)
    # the monitor joined within the run's 6 s and followed it to the end: plots at 50 Hz of sim time
    assert rows[("/plots/position/state", "Scalars")] > 50
    assert rows[("/world/links", "Capsules3D")] > 20
