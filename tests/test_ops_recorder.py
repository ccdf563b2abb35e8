"""ops.recorder: MCAP channels/schemas, sequence gaps, chunking vs ~1 s of traffic, a SIGKILLed recorder's
file,
and (with real Zenoh on loopback) two runs recorded at once without mixing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest
from mcap.reader import make_reader

from bus import codec, keys
from bus.messages import (
    ClockTick,
    ControllerTelemetry,
    Desired,
    DriverCommand,
    Header,
    MocapPose,
    OpsEvent,
    RobotSensors,
    Truth,
)
from ops.recorder import CHUNK_SIZE, MAX_CHUNK_AGE_S, McapLog, read_messages, read_summary

ROOT = Path(__file__).resolve().parents[1]
M = 12  # 2020 thrusters


def _h(seq: int, source: str, tick: int) -> Header:
    return Header(seq=seq, stamp_ns=tick * 10_000_000, source=source)


def tick_messages(k: int) -> list[tuple[str, msgspec.Struct]]:
    """One lockstep tick of the 2020 rig with realistic (non-round) numbers: what the recorder sees."""
    f = 0.123456789 + k * 1e-3
    z3, z4, z8, z14 = [f] * 3, [0.0, 0.0, 0.7071067811865476, 0.7071067811865476], [f] * 8, [f] * 14
    return [
        (
            "plant/truth",
            Truth(
                header=_h(k, "plant_emulator", k),
                tick=k,
                position=z3,
                quaternion=z4,
                q=z8,
                v=z3,
                omega=z3,
                qdot=z8,
                thrust=[f] * M,
                joint_torque=z8,
                link_position=[z3] * 9,
                link_quaternion=[z4] * 9,
            ),
        ),
        (
            "robot/sensors",
            RobotSensors(
                header=_h(k, "plant_emulator", k), tick=k, sample_ns=k * 10_000_000, quaternion=z4, q=z8
            ),
        ),
        ("clock", ClockTick(header=_h(k, "plant_emulator", k), tick=k, sim_ns=k * 10_000_000)),
        (
            "mocap/pose",
            MocapPose(
                header=_h(k, "mocap_bridge", k),
                tick=k,
                frame=k,
                sample_ns=k * 10_000_000,
                valid=True,
                position=z3,
                quaternion=z4,
            ),
        ),
        (
            "controller/desired",
            Desired(
                header=_h(k, "controller", k), tick=k, thrust=[f] * M, joint_torque=z8, joint_reference=z8
            ),
        ),
        (
            "controller/telemetry",
            ControllerTelemetry(
                header=_h(k, "controller", k),
                tick=k,
                law="gsta_adaptive",
                observer="ekf",
                sigma=z14,
                k1=z14,
                k2=z14,
                position_d=z3,
                quaternion_d=z4,
                q_d=z8,
                zeta_d=z14,
                position_hat=z3,
                quaternion_hat=z4,
                q_hat=z8,
                zeta_hat=z14,
                tau=z14,
                wrench_error=[f] * 6,
                task_error=[],
                compute_ns=412345,
                budget_ns=10_000_000,
                input_age_ns={"mocap/pose": 1234567, "robot/sensors": 234567},
            ),
        ),
        (
            "driver/command",
            DriverCommand(
                header=_h(k, "thruster_driver", k),
                tick=k,
                thruster_command=[f] * M,
                joint_torque=z8,
                joint_reference=z8,
                armed=True,
                watchdog=False,
                desired_age_ns=12345,
            ),
        ),
    ]


def test_channels_schemas_and_payloads_round_trip(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path, "r1")
    sent = []
    for k in range(50):
        for suffix, msg in tick_messages(k):
            payload = codec.encode(msg)
            sent.append(("/" + suffix, payload, msg.header.stamp_ns))
            assert log.write(keys.key("r1", suffix), payload, recv_ns=10**12 + len(sent))
    summary = log.finish()
    assert summary["messages"] == 350 and summary["gaps"] == 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        got = [(ch.topic, bytes(m.data), sc, m) for sc, ch, m in reader.iter_messages(log_time_order=False)]
        stats = reader.get_summary().statistics
        header = reader.get_header()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    # topics without the run id, exact bytes, file order; log time = the message's stamp
    assert [(t, d, m.log_time) for t, d, _, m in got] == sent
    assert [m.publish_time for *_, m in got] == [10**12 + i + 1 for i in range(350)]  # the receive instant
    assert header.profile == "aiauv"
    assert meta["recorder.run"]["run_id"] == "r1" and "stamp_ns" in meta["recorder.run"]["log_time"]
    assert stats.message_count == 350 and stats.channel_count == 7
    for topic, data, schema, _ in got:
        assert schema.encoding == "jsonschema"
        tp = {s: type(m) for s, m in tick_messages(0)}[topic.removeprefix("/")]
        assert schema.name == tp.__name__
        codec.decode(tp, data, topic)  # decodes against the same type the schema was made from
        json.loads(schema.data)  # a JSON Schema document
    assert read_summary(path)["topics"]["plant/truth"]["messages"] == 50


def test_sequence_gaps_and_reorders_are_counted_per_publisher(tmp_path):
    log = McapLog(tmp_path / "g.mcap", "r1")
    k_events = keys.key("r1", "ops/events")
    for seq in [0, 1, 2, 6, 7, 7, 10]:  # 3 missing (3,4,5), 1 duplicate, 2 missing (8,9)
        log.write(k_events, codec.encode(OpsEvent(header=Header(seq=seq, source="ops"), kind="info")))
    for seq in [0, 1, 2]:  # another publisher on the same topic: its own sequence, no gap
        log.write(k_events, codec.encode(OpsEvent(header=Header(seq=seq, source="controller"), kind="info")))
    log.write(k_events, b"{not json")
    s = log.finish()["topics"]["ops/events"]
    assert (s["messages"], s["gaps"], s["gap_events"], s["reordered"], s["malformed"]) == (11, 5, 2, 1, 1)
    assert len(list(read_messages(tmp_path / "g.mcap"))) == 11  # malformed payloads are still recorded


def test_foreign_keys_are_not_written(tmp_path):
    log = McapLog(tmp_path / "f.mcap", "r1")
    payload = codec.encode(ClockTick(tick=0, sim_ns=0))
    assert not log.write("aiauv/r10/clock", payload)  # prefix of another run id: not ours
    assert not log.write("aiauv/r2/clock", payload)
    assert log.write("aiauv/r1/clock", payload)
    s = log.finish()
    assert s["foreign"] == 2 and s["messages"] == 1
    assert [m.topic for m in read_messages(tmp_path / "f.mcap")] == ["/clock"]


def test_chunk_holds_at_most_about_a_second_of_100hz_traffic(tmp_path):
    per_tick = sum(len(codec.encode(m)) for _, m in tick_messages(123))
    per_second = 100 * per_tick
    assert 3_000 < per_tick < 20_000  # the estimate in the module docstring: ~7 kB per tick
    assert CHUNK_SIZE <= per_second, f"a {CHUNK_SIZE} B chunk is {CHUNK_SIZE / per_second:.2f} s at 100 Hz"
    path = tmp_path / "c.mcap"
    log = McapLog(path, "r1", max_chunk_age_s=60.0)  # size-limited only
    for k in range(300):  # 3 s of traffic
        for suffix, msg in tick_messages(k):
            log.write(keys.key("r1", suffix), codec.encode(msg))
    log.finish()
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    spans_s = [(c.message_end_time - c.message_start_time) / 1e9 for c in chunks]
    sizes = [c.uncompressed_size for c in chunks]
    assert len(chunks) >= 3 * per_second // CHUNK_SIZE
    assert max(sizes) <= CHUNK_SIZE + per_tick  # closes at the first message over the limit
    assert all(c.compression == "zstd" and c.compressed_size < c.uncompressed_size / 3 for c in chunks)
    assert max(spans_s) < 1.0  # wall span; trivially true here, but the size bound above is the point


def test_idle_chunk_is_closed_by_age(tmp_path):
    path = tmp_path / "a.mcap"
    log = McapLog(path, "r1", max_chunk_age_s=0.05)
    log.write(keys.key("r1", "clock"), codec.encode(ClockTick(tick=0, sim_ns=0)))
    size_before = path.stat().st_size
    time.sleep(0.06)
    log.maybe_flush()
    assert path.stat().st_size > size_before + 50  # the chunk reached the file before finish()
    assert [m.topic for m in read_messages(path)] == ["/clock"]  # readable without footer
    log.finish()


WRITER = r"""
import sys, time
sys.path.insert(0, {root!r})
from bus import codec, keys
from tests.test_ops_recorder import tick_messages
from ops.recorder import McapLog
log = McapLog({path!r}, "rk", max_chunk_age_s={age})
t0 = time.monotonic()
for k in range(100000):
    for suffix, msg in tick_messages(k):
        log.write(keys.key("rk", suffix), codec.encode(msg))
    print(k, time.monotonic(), flush=True)
    time.sleep(max(0.0, t0 + (k + 1) * 0.01 - time.monotonic()))   # 100 Hz, real time
"""


def test_sigkilled_writer_leaves_a_readable_prefix_losing_under_a_second(tmp_path):
    path = tmp_path / "killed.mcap"
    code = WRITER.format(root=str(ROOT), path=str(path), age=MAX_CHUNK_AGE_S)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    written: dict[int, float] = {}  # tick -> the writer's CLOCK_MONOTONIC when write() returned
    kill_at = None
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        k, t = line.split()
        written[int(k)] = float(t)
        if kill_at is None and int(k) >= 150:  # >= 1.5 s of traffic, then 0.77 s more: mid-chunk
            kill_at = time.monotonic() + 0.77
        if kill_at is not None and time.monotonic() >= kill_at:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=5)
    last = max(written)
    assert proc.returncode == -signal.SIGKILL and last > 150
    msgs = list(read_messages(path))
    ticks = [json.loads(m.data)["tick"] for m in msgs if m.topic.endswith("/clock")]
    assert ticks == list(range(len(ticks)))  # a clean prefix, nothing torn or reordered
    lost_s = written[last] - written[ticks[-1]]  # wall time of traffic lost (load-proof, unlike tick counts)
    assert 0.0 <= lost_s <= 1.0, f"lost {lost_s:.2f} s of traffic ({last - ticks[-1]} ticks)"
    assert read_summary(path) is None  # no finish(): no summary, and the reader copes


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ValueError, match="chunk_size"):
        McapLog(tmp_path / "x.mcap", "r1", chunk_size=0)
    with pytest.raises(ValueError, match="compression"):
        McapLog(tmp_path / "x.mcap", "r1", compression="gzip")
    with pytest.raises(ValueError, match="run id"):
        McapLog(tmp_path / "x.mcap", "a/b")


def _recorded(path) -> int:
    """Messages readable in a log being written (0 while it has no complete chunk)."""
    try:
        return sum(1 for _ in read_messages(path))
    except Exception:  # noqa: BLE001 - a file being written: not readable yet
        return 0


def test_two_runs_at_once_never_mix(tmp_path):
    """Issue 4: two recorders of two runs on one Zenoh network (one hub, as two launches on one machine would
    share a host), one run id a string prefix of the other: each log holds exactly its own run's messages."""
    from waiting import subscribed, until  # here: the writer subprocess imports this module from the root

    from bus.lifecycle import Control, Outlet
    from bus.session import env_for, launcher_configs

    hub, node = launcher_configs()
    env = {**os.environ, **env_for(node), "PYTHONPATH": str(ROOT)}
    runs = ("iso1", "iso10")
    with Control(runs[0], hub) as ctl:
        procs = {
            r: subprocess.Popen(
                [sys.executable, "-m", "ops.recorder", "--run-id", r, "--out", str(tmp_path / f"{r}.mcap")],
                env=env,
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for r in runs
        }
        other = Control(runs[1], session=ctl.session)
        try:
            ctl.wait_for(["recorder"], timeout_s=20)
            other.wait_for(["recorder"], timeout_s=20)
            for r in runs:
                subscribed(ctl.session, f"aiauv/{r}/clock")
            outlets = {r: Outlet(ctl.session, r, f"pub_{r}", ["clock", "ops/events"]) for r in runs}
            for k in range(200):
                for i, r in enumerate(runs):
                    outlets[r].publish("clock", ClockTick(tick=k, sim_ns=(i + 1) * k), k)
            outlets[runs[1]].publish("ops/events", OpsEvent(kind="info", text="only in iso10"), 0)
            for r in runs:  # every message is in the file (its chunks close by age) before the stop
                want = 200 + (r == "iso10")
                until(lambda r=r, n=want: _recorded(tmp_path / f"{r}.mcap") >= n, what=f"{r}'s log")
            for r in runs:
                procs[r].send_signal(signal.SIGTERM)
            logs = {r: procs[r].communicate(timeout=10)[0] for r in runs}
            for o in outlets.values():
                o.close()
        finally:
            other.close()
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
    for i, r in enumerate(runs):
        assert procs[r].returncode == 0, logs[r]
        msgs = list(read_messages(tmp_path / f"{r}.mcap"))
        assert {m.suffix for m in msgs} <= {"clock", "ops/events"}
        from ops.analysis import read_mcap

        assert read_mcap(tmp_path / f"{r}.mcap").run_id == r  # the run id is in the metadata
        clock = [json.loads(m.data) for m in msgs if m.topic.endswith("/clock")]
        assert [c["tick"] for c in clock] == list(range(200))
        assert all(c["sim_ns"] == (i + 1) * c["tick"] and c["header"]["source"] == f"pub_{r}" for c in clock)
        s = read_summary(tmp_path / f"{r}.mcap")
        assert s["foreign"] == 0 and s["gaps"] == 0 and s["topics"]["clock"]["messages"] == 200
        assert ("ops/events" in s["topics"]) == (r == "iso10")


def test_logs_with_run_id_topics_are_still_read(tmp_path):
    """Logs written before the run id left the topic names (``aiauv/<run>/<suffix>``) read as before."""
    from mcap.writer import Writer

    from ops.analysis import read_mcap
    from ops.recorder import split_topic

    assert split_topic("/plant/truth") == ("", "plant/truth")
    assert split_topic("aiauv/old1/plant/truth") == ("old1", "plant/truth")
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("aiauv/old1/clock", "json", 0)
        for k in range(5):
            w.add_message(cid, log_time=k, publish_time=k, data=codec.encode(ClockTick(tick=k, sim_ns=k)))
        w.finish()
    log = read_mcap(path)
    assert log.run_id == "old1" and [m["tick"] for m in log.get("clock")] == list(range(5))
    assert {m.suffix for m in read_messages(path)} == {"clock"}


def test_scenario_and_run_status_are_attached(tmp_path):
    from ops.recorder import read_attachment

    path = tmp_path / "s.mcap"
    scenario = json.dumps({"scenario": {"name": "x", "seed": 3}}).encode()
    log = McapLog(path, "r1", scenario=scenario)
    status = {"ok": False, "reason": "controller stalled", "exit_code": 1}
    log.write(keys.key("r1", "ops/events"), codec.encode(OpsEvent(kind="stop", text="a status came after")))
    log.write(
        keys.key("r1", "ops/events"),
        codec.encode(OpsEvent(kind="info", node="recorder", text=json.dumps(status))),
    )
    log.finish()
    assert read_attachment(path, "scenario.json") == scenario
    got = json.loads(read_attachment(path, "status.json"))
    assert got == {"known": "true", "ok": "false", "reason": "controller stalled", "exit_code": "1"}
    with open(path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta["run.status"] == got
    # without the launcher's status event: the last stop event's reason; without either: unknown
    log = McapLog(tmp_path / "t.mcap", "r1")
    log.write(keys.key("r1", "ops/events"), codec.encode(OpsEvent(kind="stop", text="duration reached")))
    log.finish()
    assert json.loads(read_attachment(tmp_path / "t.mcap", "status.json")) == {
        "known": "true",
        "reason": "duration reached",
    }
    McapLog(tmp_path / "u.mcap", "r1").finish()
    assert json.loads(read_attachment(tmp_path / "u.mcap", "status.json")) == {"known": "false"}
