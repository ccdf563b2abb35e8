"""ops.inproc, the in-process lockstep transport: the same scenario and seed on both transports give the same
recorded payloads, message by message (real MCAP files from ``ops.launcher.run_scenario``, the Zenoh rig's
five processes on loopback against one process); faults act as in the Zenoh rig; ``ops run --transport``.

The fields allowed to differ are those measured on the wall clock (``ops.inproc.WALL_CLOCK_FIELDS``: the
controller telemetry's ``compute_ns`` and ``deadline_misses``) and the whole of ``ops/events`` (the
launcher's events and the runners' perf counters carry CLOCK_MONOTONIC stamps and wall-clock timings).
Topics are matched by their key suffix, whatever prefix the recorder gives the channel.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgspec
import numpy as np
import pytest

from bus.config import ConfigError
from bus.messages import TOPICS
from ops import inproc, launcher
from ops import scenario as scenarios
from ops.recorder import read_messages, read_summary

ROOT = Path(__file__).resolve().parents[1]
FOXGLOVE = ["/foxglove/scene", "/foxglove/transforms"]  # derived by the recorder from plant/truth
DATA_TOPICS = sorted(set(TOPICS) - {"ops/events", "ops/control"}) + FOXGLOVE
RECORDED = set(TOPICS) | set(FOXGLOVE)


def by_suffix(mcap: Path) -> dict[str, list[bytes]]:
    """The payloads of an MCAP file per topic suffix (the longest bus suffix the channel's topic ends in)."""
    out: dict[str, list[bytes]] = {}
    for m in read_messages(mcap):
        if m.topic.startswith("/foxglove/"):  # derived by the recorder from plant/truth: compared too
            out.setdefault(m.topic, []).append(m.data)
            continue
        suffix = max((s for s in TOPICS if m.topic.endswith(s)), key=len)
        out.setdefault(suffix, []).append(m.data)
    return out


def comparable(suffix: str, payloads: list[bytes]) -> list:
    """Payload bytes, or (topics with wall-clock fields) the decoded mapping without those fields."""
    fields = inproc.WALL_CLOCK_FIELDS.get(suffix)
    if not fields:
        return payloads
    out = []
    for data in payloads:
        d = msgspec.json.decode(data)
        for f in fields:
            d.pop(f)
        out.append(d)
    return out


def both(tmp_path: Path, name: str, overrides: dict) -> dict[str, tuple]:
    runs = {}
    for transport in ("zenoh", "inproc"):
        sc = scenarios.load(name, {**overrides, "scenario.transport": transport})
        outcome, run_dir = launcher.run_scenario(sc, tmp_path / transport, progress=False)
        assert outcome.ok and outcome.reason == "completed", (transport, outcome)
        status = json.loads((run_dir / "status.json").read_text())
        assert status["ok"] and status["exit_code"] == 0
        assert json.loads((run_dir / "scenario.json").read_text())["scenario"]["transport"] == transport
        runs[transport] = (by_suffix(run_dir / launcher.MCAP_NAME), run_dir)
    return runs


LAB_FAULTS = {
    "scenario.duration_s": 3.0, "scenario.seed": 5, "plant.profile": "lab", "mocap.profile": "lab",
    "faults.events": [{"kind": "mocap_blackout", "at_s": 1.0, "duration_s": 0.5},
                      {"kind": "thruster_failure", "at_s": 1.5, "index": 3}],
}  # fmt: skip


@pytest.mark.slow
def test_lab_profile_with_faults_records_the_zenoh_rigs_bytes(tmp_path):
    """Lab plant and mocap (20 ms latency: the bridge gates on truth k-1; noise, dropouts), a 0.5 s mocap
    blackout and thruster 3 failing at 1.5 s, 3 s of sim time, seed 5: every data topic holds the same number
    of messages with the same bytes on both transports (telemetry: all but its wall-clock fields)."""
    runs = both(tmp_path, "inspection_2020_short", LAB_FAULTS)
    (z, _), (i, run_dir) = runs["zenoh"], runs["inproc"]
    assert set(z) == set(i) == RECORDED
    for suffix in DATA_TOPICS:
        assert len(z[suffix]) == len(i[suffix]) == (31 if suffix == "/foxglove/scene" else 301), suffix
        assert comparable(suffix, z[suffix]) == comparable(suffix, i[suffix]), f"{suffix} differs"
    # ... and the comparison is not that of two empty or trivial runs: the faults acted, on both
    poses = [msgspec.json.decode(p) for p in i["mocap/pose"]]
    blackout = [p for p in poses if 1.0 <= p["tick"] * 0.01 < 1.5 - 1e-9]
    assert blackout and all(not p["valid"] and p["reason"] == "dropout" for p in blackout)
    assert sum(p["valid"] for p in poses) > 200
    truth = [msgspec.json.decode(p) for p in i["plant/truth"]]
    desired = [msgspec.json.decode(p) for p in i["controller/desired"]]
    after = np.abs([t["thrust"][3] for t in truth if t["tick"] >= 152])  # the lab thruster's lag decays
    assert np.all(np.diff(after) <= 0.0) and after[-50:].max() < 1e-3
    assert max(abs(d["thrust"][3]) for d in desired if d["tick"] * 0.01 > 1.5) > 0.1  # it was asked for
    # wall-clock fields really are wall-clock: the controller's compute time differs between the runs
    tz = [msgspec.json.decode(p)["compute_ns"] for p in z["controller/telemetry"]]
    ti = [msgspec.json.decode(p)["compute_ns"] for p in i["controller/telemetry"]]
    assert tz != ti and min(ti) > 0
    # the in-process run directory: what ops run writes, less the processes
    assert (run_dir / "logs" / "inproc.log").is_file() and not (run_dir / "processes.json").exists()
    summary = read_summary(run_dir / launcher.MCAP_NAME)
    bus_messages = sum(len(v) for k, v in i.items() if k not in FOXGLOVE)
    assert summary["gaps"] == 0 and summary["messages"] == bus_messages
    kinds = [msgspec.json.decode(p)["kind"] for p in i["ops/events"]]
    assert kinds[:2] == ["arm", "start"] and kinds.count("fault") == 2 and kinds[-2:] == ["disarm", "stop"]


@pytest.mark.slow
def test_rates_that_divide_the_tick_and_a_command_delay(tmp_path):
    """Sensors and mocap at 50 Hz on the 100 Hz tick (the controller gates on them every other tick) and
    scenario.command_delay_ticks = 1: the same bytes on both transports."""
    runs = both(
        tmp_path,
        "inspection_2020_short",
        {
            "scenario.duration_s": 2.0,
            "rates.sensors_hz": 50.0,
            "rates.mocap_hz": 50.0,
            "scenario.command_delay_ticks": 1,
        },
    )
    (z, _), (i, _) = runs["zenoh"], runs["inproc"]
    assert len(i["robot/sensors"]) == len(i["mocap/pose"]) == 101 and len(i["clock"]) == 201
    for suffix in DATA_TOPICS:
        assert comparable(suffix, z[suffix]) == comparable(suffix, i[suffix]), f"{suffix} differs"
    import vehicle

    f_max = np.array([th.max_thrust_n for th in vehicle.eelume_2020().thrusters])
    thrust = np.array([msgspec.json.decode(p)["thrust"] for p in i["plant/truth"]])
    command = np.array([msgspec.json.decode(p)["thruster_command"] for p in i["driver/command"]])
    assert np.abs(command).max() > 0.1 and np.all(thrust[:2] == 0.0)  # truth k+2 has command k's thrust
    np.testing.assert_allclose(thrust[2:], command[:-2] / 100.0 * f_max, atol=1e-9)


def _short(**over):
    return {
        "scenario": {"name": "inproc_unit", "duration_s": 1.0, "seed": 3},
        "plant": {"profile": "lab"},
        "mocap": {"profile": "lab"},
        **over,
    }


def _encoded(res, suffix):
    from bus.codec import encode

    return [encode(m) for m in res.messages[suffix]]


def test_a_short_pause_changes_nothing_and_a_long_one_is_a_stall():
    """pause (SIGSTOP in the Zenoh rig) of the controller: shorter than bus.lockstep_timeout_s, the chain
    waits and the run is the same; longer, the driver that waits on it reports the stall and the run fails."""
    plain = inproc.run(_short())
    paused = inproc.run(
        _short(faults={"events": [{"kind": "pause", "node": "controller", "at_s": 0.5, "duration_s": 0.2}]})
    )
    assert plain.outcome.ok and paused.outcome.ok
    assert paused.outcome.wall_time_s > 0.2
    for suffix in ("plant/truth", "mocap/pose", "controller/desired", "driver/command"):
        assert _encoded(plain, suffix) == _encoded(paused, suffix), suffix
    stalled = inproc.run(
        _short(
            bus={"lockstep_timeout_s": 0.1},
            faults={"events": [{"kind": "pause", "node": "controller", "at_s": 0.5, "duration_s": 0.3}]},
        )
    )
    o = stalled.outcome
    assert not o.ok and o.failed_node == "thruster_driver"
    assert "stall" in o.reason and "controller" in o.reason
    assert o.ticks == 49 and o.exit_code == 1
    stalls = [e for e in stalled.messages["ops/events"] if e.kind == "stall"]
    assert [e.node for e in stalls] == ["thruster_driver"]


def test_kill_ends_the_run_failed_naming_the_node(tmp_path):
    res = inproc.run(
        _short(faults={"events": [{"kind": "kill", "node": "mocap_bridge", "at_s": 0.3}]}), out_dir=tmp_path
    )
    o = res.outcome
    assert not o.ok and o.failed_node == "mocap_bridge" and "killed" in o.reason
    assert len(res.messages["plant/truth"]) == 30  # ticks 0..29 ran, tick 30 (0.3 s) did not
    status = json.loads((res.run_dir / "status.json").read_text())
    assert status["exit_code"] == 1 and status["exit_codes"]["mocap_bridge"] == -9
    assert len(by_suffix(res.run_dir / launcher.MCAP_NAME)["plant/truth"]) == 30  # what ran is recorded


def test_a_node_error_fails_the_run_naming_the_node():
    """A node whose tick raises (here the controller's, made to fail at tick 20) ends the run there, failed,
    with the error on ops/events under the node's name, as the Zenoh rig's runner reports it."""
    sc = scenarios.validate(_short())
    events = []
    rig = inproc.build(
        sc.resolved(), "unit-error", tap=lambda s, m: events.append(m) if s == "ops/events" else None
    )
    node = rig.runners["controller"].node
    real = node.on_tick

    def failing(tick, t, inputs):
        if tick == 20:
            raise RuntimeError("injected")
        return real(tick, t, inputs)

    node.on_tick = failing
    res = inproc.loop(rig, sc.faults.events)
    o = res.outcome
    assert not o.ok and o.failed_node == "controller" and o.exit_code == 1
    assert o.reason == "controller reported error: RuntimeError: injected" and res.tick == 19
    assert [(e.kind, e.node, e.tick) for e in events if e.kind == "error"] == [("error", "controller", 20)]
    assert rig.runners["thruster_driver"].perf.ticks == 20  # the driver never saw desired 20


def test_realtime_is_refused_by_name():
    with pytest.raises(ConfigError) as exc:
        scenarios.load("inspection_2020_short", {"scenario.transport": "inproc", "scenario.mode": "realtime"})
    assert exc.value.key == "scenario.transport" and "lockstep" in str(exc.value)
    with pytest.raises(ConfigError) as exc:
        scenarios.load("inspection_2020_short", {"scenario.transport": "udp"})
    assert exc.value.key == "scenario.transport"


def test_ops_run_transport_inproc(tmp_path):
    """`ops run --transport inproc` as a real process: exit 0, the run directory on stdout's last line with
    the MCAP, the status, the analysis; realtime with inproc exits 2 naming the key, before anything runs."""
    cmd = [
        sys.executable,
        "-m",
        "ops",
        "run",
        "inspection_2020_short",
        "--transport",
        "inproc",
        "--duration",
        "0.5",
        "--out",
        str(tmp_path),
        "--quiet",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    run_dir = Path(p.stdout.strip().splitlines()[-1])
    assert run_dir.parent == tmp_path and (run_dir / "run.mcap").is_file()
    assert json.loads((run_dir / "status.json").read_text())["ok"]
    assert (run_dir / "metrics.json").is_file()
    assert len(by_suffix(run_dir / "run.mcap")["clock"]) == 51
    p = subprocess.run(
        [*cmd[:-3], "--mode", "realtime", "--out", str(tmp_path / "rt")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert p.returncode == 2 and "scenario.transport" in p.stderr
    assert not (tmp_path / "rt").exists()


def test_the_study_api_arrays_are_the_recorded_messages(tmp_path):
    """ops.inproc.run with out_dir: the run directory of `ops run`, and its arrays and messages are the MCAP's
    payloads (the messages as they were put, encoded once)."""
    from bus.codec import encode

    res = inproc.run(_short(), out_dir=tmp_path)
    assert res.outcome.ok and res.run_dir.parent == tmp_path
    assert json.loads((res.run_dir / "status.json").read_text())["ok"]
    assert (res.run_dir / "scenario.json").is_file()
    recorded = by_suffix(res.run_dir / launcher.MCAP_NAME)
    for suffix in sorted(set(TOPICS) - {"ops/events", "ops/control"}):
        assert [encode(m) for m in res.messages[suffix]] == recorded[suffix], suffix
    truth = [msgspec.json.decode(p) for p in recorded["plant/truth"]]
    assert res.position.tolist() == [t["position"] for t in truth] and len(res.t) == 101
    commands = [msgspec.json.decode(p)["thruster_command"] for p in recorded["driver/command"]]
    assert res.command.tolist() == commands
