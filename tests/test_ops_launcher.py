"""ops.launcher: real child processes on a real Zenoh bus (loopback): a clean run, a child killed mid-run, a
child exiting with an error, a stalled run, a stall event, Ctrl-C — each ends as it must, names the child,
stops
the others and leaves a readable MCAP."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from bus.session import env_for, launcher_configs
from ops.launcher import BusLink, NodeSpec, Supervisor
from ops.progress import quaternion_angle
from ops.recorder import read_messages, read_summary

ROOT = Path(__file__).resolve().parents[1]
FAKE = str(ROOT / "tests" / "ops_fake_node.py")
PY = sys.executable


def _specs(run_id, run_dir, duration, extra=None):
    extra = extra or {}
    specs = []
    for name, flags in (("plant_emulator", ["--clock"]), ("controller", []), ("thruster_driver", [])):
        argv = (
            PY,
            FAKE,
            "--run-id",
            run_id,
            "--name",
            name,
            "--duration",
            str(duration),
            *flags,
            *extra.get(name, []),
        )
        specs.append(NodeSpec(name, argv))
    specs.append(
        NodeSpec(
            "recorder",
            (PY, "-m", "ops.recorder", "--run-id", run_id, "--out", str(run_dir / "run.mcap")),
            exits_at_end=False,
        )
    )
    return specs


def _supervise(tmp_path, run_id, duration, extra=None, stall_timeout_s=5.0, faults=()):
    run_dir = tmp_path / run_id
    hub, node = launcher_configs()
    sup = Supervisor(
        _specs(run_id, run_dir, duration, extra),
        run_dir,
        duration_s=duration,
        period_s=0.01,
        env={**env_for(node), "PYTHONPATH": str(ROOT)},
        start_timeout_s=20.0,
        stall_timeout_s=stall_timeout_s,
        faults=faults,
        progress=False,
    )
    return sup, run_dir, (lambda: BusLink(run_id, hub))


def _clock_ticks(path):
    return [json.loads(m.data)["tick"] for m in read_messages(path) if m.topic.endswith("/clock")]


def test_clean_run_completes_and_records_everything(tmp_path):
    sup, run_dir, link = _supervise(tmp_path, "ok1", duration=1.0)
    out = sup.run(link)
    assert out.ok and out.exit_code == 0, out.reason
    assert out.exit_codes == {"plant_emulator": 0, "controller": 0, "thruster_driver": 0, "recorder": 0}
    assert abs(out.sim_time_s - 1.0) < 1e-9 and out.ticks == 100
    ticks = _clock_ticks(run_dir / "run.mcap")
    assert ticks == list(range(101))  # every tick 0..100 recorded, none lost, in order
    summary = read_summary(run_dir / "run.mcap")
    assert summary["topics"]["clock"]["messages"] == 101 and summary["gaps"] == 0
    kinds = [
        json.loads(m.data)["kind"] for m in read_messages(run_dir / "run.mcap") if "ops/events" in m.topic
    ]
    # arm goes out before start (the driver holds it to its tick 0); stop ends outside monitors
    assert kinds[:2] == ["arm", "start"] and "disarm" in kinds and "stop" in kinds
    status = json.loads((run_dir / "status.json").read_text())
    assert status["ok"] and status["exit_code"] == 0
    assert (run_dir / "logs" / "controller.log").read_text().strip().endswith("controller: done")
    # the progress error: truth x = 0.01 t against reference x = 0 -> 1 cm at t = 1 s
    assert abs(sup.progress.position_error_m - 0.01 * sup.progress.sim_s) < 2e-4
    assert sup.progress.orientation_error_deg == 0.0


def test_killed_child_fails_the_run_naming_it(tmp_path):
    """The kill ends the 30 s run at once (the 2 s bar of a quiet host is benchmarks/bench_failover.py's)."""
    sup, run_dir, link = _supervise(tmp_path, "kill1", duration=30.0)
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("out", sup.run(link)))
    th.start()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and sup.progress.sim_s < 0.5:
        time.sleep(0.05)
    assert sup.progress.sim_s >= 0.5, "the run did not start"
    pid = json.loads((run_dir / "processes.json").read_text())["controller"]["pid"]
    t_kill = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    th.join(timeout=60)
    elapsed = time.monotonic() - t_kill
    out = result["out"]
    assert not out.ok and out.exit_code != 0
    assert out.failed_node == "controller" and "SIGKILL" in out.reason
    assert out.sim_time_s < 29.0, f"took {elapsed:.2f} s"  # the kill ended it, not the duration
    assert all(rc is not None for rc in out.exit_codes.values())  # nobody left running
    ticks = _clock_ticks(run_dir / "run.mcap")
    assert len(ticks) > 40 and ticks == list(range(len(ticks)))  # readable, a clean prefix


def test_child_error_exit_is_named_with_its_code(tmp_path):
    sup, run_dir, link = _supervise(
        tmp_path, "err1", duration=5.0, extra={"thruster_driver": ["--exit-at", "0.3", "--code", "7"]}
    )
    out = sup.run(link)
    assert not out.ok and out.failed_node == "thruster_driver" and "exited with code 7" in out.reason
    assert out.exit_codes["thruster_driver"] == 7
    assert read_summary(run_dir / "run.mcap") is not None  # recorder stopped cleanly, last


def test_stalled_clock_is_a_failure_after_the_stall_timeout(tmp_path):
    sup, run_dir, link = _supervise(
        tmp_path, "stall1", duration=20.0, stall_timeout_s=1.0, extra={"plant_emulator": ["--hang-at", "0.5"]}
    )
    t0 = time.monotonic()
    out = sup.run(link)
    assert not out.ok and "stopped answering" in out.reason
    assert 0.45 <= out.sim_time_s <= 0.5 + 1e-9
    assert time.monotonic() - t0 < 20.0


def test_stall_event_from_a_node_fails_the_run(tmp_path):
    sup, _, link = _supervise(
        tmp_path, "stallev1", duration=20.0, extra={"controller": ["--stall-at", "0.2"]}
    )
    out = sup.run(link)
    assert not out.ok and out.failed_node == "controller" and "gate robot/sensors" in out.reason


def test_scheduled_kill_fault_is_applied_at_its_sim_time(tmp_path):
    from ops.scenario import Fault

    sup, _, link = _supervise(
        tmp_path, "fault1", duration=20.0, faults=[Fault(kind="kill", at_s=0.4, node="thruster_driver")]
    )
    out = sup.run(link)
    assert not out.ok and out.failed_node == "thruster_driver" and "SIGKILL" in out.reason
    assert 0.4 <= out.sim_time_s < 1.0


def test_sigterm_ignoring_child_is_killed_in_the_stop(tmp_path):
    sup, _, link = _supervise(
        tmp_path, "term1", duration=0.5, stall_timeout_s=1.0, extra={"controller": ["--ignore-term"]}
    )
    t0 = time.monotonic()
    out = sup.run(link)
    # the stubborn controller never exits at the end -> the others finish; the run is still alive ... until
    # the stall timeout: the clock stopped at the end. Either way, nobody may survive the stop.
    assert all(rc is not None for rc in out.exit_codes.values())
    assert out.exit_codes["controller"] == -signal.SIGKILL
    assert time.monotonic() - t0 < 15


SCRIPT = r"""
import sys
sys.path.insert(0, {root!r})
from pathlib import Path
from tests.test_ops_launcher import _supervise
sup, run_dir, link = _supervise(Path({tmp!r}), "int1", duration=30.0)
out = sup.run(link)
print("EXIT", out.exit_code, out.reason, flush=True)
sys.exit(out.exit_code)
"""


def test_ctrl_c_stops_cleanly_and_keeps_the_log(tmp_path):
    proc = subprocess.Popen(
        [PY, "-c", SCRIPT.format(root=str(ROOT), tmp=str(tmp_path))],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    mcap = tmp_path / "int1" / "run.mcap"
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not (mcap.exists() and mcap.stat().st_size > 4000):
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=15)
    assert proc.returncode == 130, stdout
    assert "interrupted" in stdout
    status = json.loads((tmp_path / "int1" / "status.json").read_text())
    assert status["interrupted"] and all(rc is not None for rc in status["exit_codes"].values())
    assert read_summary(mcap)["topics"]["clock"]["messages"] > 20  # finished file, with its summary


def test_quaternion_angle():
    import math

    assert abs(quaternion_angle([0, 0, 0, 1], [0, 0, math.sin(0.25), math.cos(0.25)]) - 0.5) < 1e-12
    assert abs(quaternion_angle([0, 0, 0, 1], [0, 0, 0, -1])) < 1e-12  # q and -q are the same rotation


def test_a_node_that_cannot_start_is_named(tmp_path):
    specs = [NodeSpec("plant_emulator", (PY, "-c", "import sys; print('boom'); sys.exit(5)"))]
    hub, node = launcher_configs()
    sup = Supervisor(specs, tmp_path / "r", duration_s=1.0, period_s=0.01, env=env_for(node), progress=False)
    out = sup.run(lambda: BusLink("nostart1", hub))
    assert not out.ok and out.failed_node == "plant_emulator" and "exited with code 5" in out.reason
    assert (tmp_path / "r" / "logs" / "plant_emulator.log").read_text().strip() == "boom"
    sup = Supervisor(specs, tmp_path / "s", duration_s=1.0, period_s=0.01, progress=False)
    out = sup.run(lambda: 1 / 0)  # the launcher's own failure: a reason, not a traceback
    assert not out.ok and "ZeroDivisionError" in out.reason and out.exit_code == 1
