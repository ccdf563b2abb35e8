"""`ops monitor RUN` joins a live `ops run` from outside the launcher (through the run directory's
bus.json), follows it to its stop event and leaves an .rrd that `rerun rrd verify` accepts (real processes,
real Zenoh)."""

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from test_ops_monitor import no_rerun_analytics, rrd_rows  # noqa: F401  (fixture: analytics off)
from waiting import collect, until

pytestmark = pytest.mark.slow
OPS = str(Path(sys.executable).with_name("ops"))


def test_monitor_attaches_to_a_live_run_by_its_directory(tmp_path):
    """The run is long (120 s) and ended by Ctrl-C once the monitor has followed 3 s of it, so that a monitor
    slow to start on a busy host still joins a live run; the launcher's stop event then ends the monitor."""
    from bus.lifecycle import Liveliness, PassiveSubscriber
    from bus.session import open_session
    from ops.cli import find_live_run

    argv = [
        OPS,
        "run",
        "--mode",
        "realtime",
        "--duration",
        "120",
        "--out",
        str(tmp_path / "runs"),
        "--no-report",
        "--quiet",
    ]
    run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    mon = None
    try:
        until(
            lambda: run.poll() is not None or list((tmp_path / "runs").glob("*/bus.json")),
            what="the run's bus.json",
        )
        assert run.poll() is None, run.stdout.read()
        run_dir = next((tmp_path / "runs").glob("*/bus.json")).parent
        run_id, _, bus = find_live_run(str(run_dir), str(tmp_path / "runs"))
        rrd = tmp_path / "live.rrd"
        mon = subprocess.Popen(
            [OPS, "monitor", str(run_dir), "--rerun", f"save={rrd}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        with open_session(bus) as session:
            alive = Liveliness(session, run_id)
            clock = PassiveSubscriber(session, run_id, f"aiauv/{run_id}/clock")
            until(lambda: mon.poll() is not None or "monitor" in alive.alive(), 120, "the monitor's token")
            assert mon.poll() is None, mon.communicate()
            clock.drain()
            collect(clock, lambda g: len(g) >= 300, 120, "3 s of the run after the monitor joined")
            clock.close()
            alive.close()
        run.send_signal(signal.SIGINT)
        assert run.wait(timeout=60) == 130, run.stdout.read()  # interrupted: the log is kept
        _, stderr = mon.communicate(timeout=90)
        assert mon.returncode == 0, stderr  # it stopped on the launcher's stop event
    finally:
        for p in (run, mon):
            if p is not None and p.poll() is None:
                p.kill()
    rows = rrd_rows(rrd)
    # the monitor followed at least 3 s of the run: plots at 50 Hz of sim time, scenes at 10 Hz
    assert rows[("/plots/position/state", "Scalars")] > 100
    assert rows[("/world/robot/link5", "Transform3D")] > 20
