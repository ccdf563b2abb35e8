"""Arming of the whole rig in real time (issue 12), `ops run` as the operator runs it, with access control:
the driver starts disarmed and ops arms it only once every node is alive and has published; a watchdog trip
(the controller paused by a scheduled fault) latches, the driver stays disarmed when fresh commands return
until `ops arm`; `ops estop` disarms at once (zero thrust and zero joint torque on the driver's next
command); Ctrl-C on `ops run` disarms before anything stops. Each is an event in the MCAP log."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rig_helpers import Log

pytestmark = pytest.mark.slow
OPS = [sys.executable, "-m", "ops"]
DRIVER_PERIOD_NS = 10_000_000


def start_run(out: Path, duration_s: float, *sets: str) -> tuple[subprocess.Popen, Path]:
    argv = [
        *OPS,
        "run",
        "inspection_2020_short",
        "--mode",
        "realtime",
        "--duration",
        str(duration_s),
        "--out",
        str(out),
        "--no-report",
        "--quiet",
        *(a for s in sets for a in ("--set", s)),
    ]
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    end = time.monotonic() + 60
    while not list(out.glob("*/bus.json")):
        assert time.monotonic() < end and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    return proc, next(out.glob("*/bus.json")).parent


def wait_for_event(run_dir: Path, predicate, timeout_s: float = 30.0):
    """Watch the live run's ops/events (as the monitor: its credentials) until predicate(event)."""
    from bus import keys
    from bus.config import from_mapping
    from bus.lifecycle import PassiveSubscriber
    from bus.messages import OpsEvent
    from bus.session import BusConfig, open_session

    bus = from_mapping(BusConfig, json.loads((run_dir / "bus.json").read_text()), "bus")
    bus = bus.for_process("monitor", {"AIAUV_ZENOH_ACCESS_DIR": str(run_dir / "access")})
    import msgspec

    dec = msgspec.json.Decoder(OpsEvent)
    with open_session(bus) as session:
        sub = PassiveSubscriber(session, run_dir.name, keys.key(run_dir.name, "ops/events"))
        end = time.monotonic() + timeout_s
        try:
            while time.monotonic() < end:
                item = sub.get(0.1)
                if item is not None and predicate(ev := dec.decode(item[1])):
                    return ev
        finally:
            sub.close()
    raise AssertionError("event not seen")


def ops(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*OPS, *args], capture_output=True, text=True, timeout=60)


def commands(log: Log):
    return [(m.log_ns, json.loads(m.data)) for m in log.by_suffix["driver/command"]]


def first_log_ns(log: Log, suffix: str) -> int:
    return log.by_suffix[suffix][0].log_ns


def event_ns(log: Log, kind: str, text: str) -> int:
    hits = [
        m.log_ns
        for m in log.by_suffix["ops/events"]
        if json.loads(m.data)["kind"] == kind and text in json.loads(m.data)["text"]
    ]
    assert hits, f"no {kind} event with {text!r}"
    return hits[0]


def test_arm_when_publishing_latch_rearm_and_estop(tmp_path):
    pause = 'faults.events=[{kind = "pause", node = "controller", at_s = 2.0, duration_s = 0.5}]'
    proc, run_dir = start_run(tmp_path, 20.0, pause)
    try:
        wait_for_event(run_dir, lambda e: "disarmed until the operator re-arms" in e.text)
        time.sleep(1.0)  # fresh commands are back; the driver must stay disarmed
        armed = ops("arm", str(run_dir))
        assert armed.returncode == 0, armed.stderr
        assert "driver armed" in armed.stdout
        time.sleep(1.0)
        stop = ops("estop", str(run_dir))
        assert stop.returncode == 0, stop.stderr
        assert "driver disarmed" in stop.stdout
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    log = Log(run_dir / "run.mcap")
    cmds = commands(log)
    t_arm = event_ns(log, "arm", "every node alive and publishing")
    # armed only once every node had published
    for suffix in ("clock", "mocap/pose", "controller/telemetry", "driver/command"):
        assert first_log_ns(log, suffix) < t_arm, suffix
    before = [c for t, c in cmds if t < t_arm]
    assert before and not any(c["armed"] for c in before)
    assert all(c["thruster_command"] == [0.0] * 12 for c in before)
    t_latch = event_ns(log, "info", "disarmed until the operator re-arms")
    t_rearm = event_ns(log, "arm", "re-armed by the operator")
    t_estop = event_ns(log, "disarm", "emergency stop")
    assert t_arm < t_latch < t_rearm < t_estop
    between = [c for t, c in cmds if t_latch < t < t_rearm]
    assert any(not c["watchdog"] for c in between)  # fresh desired commands came back ...
    assert not any(c["armed"] for c in between)  # ... and the trip stayed latched
    assert all(c["thruster_command"] == [0.0] * 12 and c["joint_torque"] == [0.0] * 8 for c in between)
    assert any(c["armed"] and any(c["thruster_command"]) for t, c in cmds if t_rearm < t < t_estop)
    after = [c for t, c in cmds if t > t_estop + 2 * DRIVER_PERIOD_NS]
    assert after and not any(c["armed"] for c in after)
    assert all(c["thruster_command"] == [0.0] * 12 and c["joint_torque"] == [0.0] * 8 for c in after)


def test_ctrl_c_disarms_before_the_processes_stop(tmp_path):
    proc, run_dir = start_run(tmp_path, 30.0)
    try:
        wait_for_event(run_dir, lambda e: e.kind == "arm")
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert json.loads((run_dir / "status.json").read_text())["interrupted"]
    log = Log(run_dir / "run.mcap")
    t_disarm = event_ns(log, "disarm", "interrupted by the operator")
    cmds = commands(log)
    assert any(c["armed"] for t, c in cmds if t < t_disarm)
    last = cmds[-1][1]
    assert cmds[-1][0] > t_disarm and not last["armed"] and last["thruster_command"] == [0.0] * 12
    assert last["joint_torque"] == [0.0] * 8
