"""ops.monitor: replay of a real MCAP and a live run on real Zenoh into .rrd files that `rerun rrd verify`
accepts; the 3D geometry against the link and thruster kinematics; decimation and backlog dropping."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from test_ops_analysis import N, write_run

from bus import codec
from bus import messages as bm
from ops import monitor as mon

RERUN = str(Path(sys.executable).with_name("rerun"))


@pytest.fixture(scope="module", autouse=True)
def no_rerun_analytics(tmp_path_factory):
    """Rerun's analytics off (the documented `rerun analytics disable`, in a private config directory)."""
    cfg = tmp_path_factory.mktemp("xdg")
    old = os.environ.get("XDG_CONFIG_HOME")
    os.environ["XDG_CONFIG_HOME"] = str(cfg)
    subprocess.run([RERUN, "analytics", "disable"], check=True, capture_output=True, timeout=60)
    assert json.loads((cfg / "rerun" / "analytics.json").read_text())["analytics_enabled"] is False
    yield
    if old is None:
        os.environ.pop("XDG_CONFIG_HOME", None)
    else:
        os.environ["XDG_CONFIG_HOME"] = old


def rrd_rows(path) -> Counter:
    """Rows per (entity, first data column) in an .rrd, from `rerun rrd verify` + `rerun rrd print`."""
    v = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert v.returncode == 0, v.stderr + v.stdout
    out = subprocess.run(
        [RERUN, "rrd", "print", str(path)], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    rows: Counter = Counter()
    for m in re.finditer(r"with (\d+) rows .* - (/\S+) - data columns: \[(\S+)", out):
        rows[(m.group(2), m.group(3).split(":")[0])] += int(m.group(1))
    return rows


PLOTS = (
    "/plots/position/state",
    "/plots/position/reference",
    "/plots/error/position",
    "/plots/error/orientation",
    "/plots/error/joints",
    "/plots/sigma/base",
    "/plots/gains/k1",
    "/plots/gains/k2",
    "/plots/thrusters/desired_n",
    "/plots/thrusters/actual_n",
    "/plots/joint_torque/desired_nm",
    "/plots/timing/compute_ms",
    "/plots/timing/input_age_ms/mocap_pose",
    "/plots/mocap/valid",
)


def test_replay_sends_every_message_as_columns(tmp_path):
    write_run(tmp_path / "run.mcap", mocap_invalid={8})
    rrd = tmp_path / "replay.rrd"
    stats = mon.replay(tmp_path / "run.mcap", sink=f"save {rrd}")
    # full rate: every message of every topic, 100 Hz in and out
    assert stats.by_topic == {
        "plant/truth": N,
        "controller/telemetry": N,
        "controller/desired": N,
        "mocap/pose": N,
    }
    assert stats.received == 5 * N and stats.malformed == 0 and stats.decimated == 0
    rows = rrd_rows(rrd)
    for entity in PLOTS:
        assert rows[(entity, "Scalars")] == N, entity
    for i in range(1, 10):  # a transform per link and tick; the capsule once, static, in the link's frame
        assert rows[(f"/world/robot/link{i}", "Transform3D")] == N
        assert rows[(f"/world/robot/link{i}/capsule", "Capsules3D")] == 1
    from ops.monitor_scene import Geometry

    for li in set(Geometry.from_name("eelume_2020").thruster_link):  # the arrows of the links with thrusters
        assert rows[(f"/world/robot/link{li + 1}/thrust", "Arrows3D")] == N
    assert rows[("/world/mocap", "Boxes3D")] == N - 1 and rows[("/world/mocap", "Clear")] == 1


def test_replay_decimates_in_sim_time_when_asked_as_live(tmp_path):
    write_run(tmp_path / "run.mcap", mocap_invalid={8})
    rrd = tmp_path / "replay.rrd"
    stats = mon.replay(tmp_path / "run.mcap", sink=f"save {rrd}", scene_hz=20.0, plot_hz=50.0, columns=False)
    # 100 Hz in, plots at 50 Hz (even ticks), the 3D scene at 20 Hz (every 5th tick): truth is logged on
    # the union of both (200 + 80 - 40 ticks), the other topics on even ticks
    assert stats.by_topic == {
        "plant/truth": 240,
        "controller/telemetry": 200,
        "controller/desired": 200,
        "mocap/pose": 200,
    }
    rows = rrd_rows(rrd)
    for entity in PLOTS:
        assert rows[(entity, "Scalars")] == 200, entity
    assert rows[("/world/robot/link1", "Transform3D")] == 80
    assert rows[("/world/mocap", "Boxes3D")] == 199 and rows[("/world/mocap", "Clear")] == 1


def _payload(suffix, tick, **kw):
    hdr = bm.Header(seq=tick, stamp_ns=10_000_000 * tick + kw.pop("offset_ns", 0), source="t")
    if suffix == "clock":
        return codec.encode(bm.ClockTick(header=hdr, tick=tick, sim_ns=10_000_000 * tick))
    return codec.encode(bm.OpsEvent(header=hdr, kind=kw.get("kind", "info"), text="x"))


def test_backlog_is_dropped_not_queued_and_bad_input_is_counted():
    rec = rr.RecordingStream("aiauv_test", recording_id="mem")
    rec.memory_recording()
    m = mon.Monitor(rec, None, max_backlog=100)
    offset = 5_000_000_000  # real-time style stamps: CLOCK_MONOTONIC = sim time + start instant
    m.handle("ops/events", _payload("ops/events", 0, offset_ns=offset))  # before any clock: no timeline yet
    assert m.stats.early == 1
    m.handle("clock", _payload("clock", 1, offset_ns=offset))
    assert m.offset_ns == offset
    m.handle_batch([("ops/events", _payload("ops/events", k, offset_ns=offset)) for k in range(10_000)])
    assert m.stats.dropped_backlog == 9_900 and m.stats.by_topic["ops/events"] == 100
    m.handle("controller/telemetry", b"{not json")
    m.handle("controller/telemetry", b'{"header": {"stamp_ns": "soon"}}')
    assert m.stats.malformed == 2
    m.handle("ops/events", _payload("ops/events", 20_000, kind="stop", offset_ns=offset))
    assert m.stopped
    for bad in ({"scene_hz": 0.0}, {"plot_hz": float("nan")}, {"arrow_m_per_n": -1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            mon.Monitor(rec, None, **bad)


def test_live_monitor_token_is_declared_once_subscribed_and_gone_on_close(tmp_path):
    """In-process `attach` on real Zenoh (loopback): ``alive/monitor`` appears after the subscription (a clock
    and a stop event published the moment the token is seen both arrive: the monitor stops by itself) and is
    gone when `attach` returns."""
    import threading

    from bus.lifecycle import Liveliness, Outlet
    from bus.session import launcher_configs, open_session

    run_id = "monalive"
    hub, node = launcher_configs()
    stop, result = threading.Event(), {}
    with open_session(hub) as session:
        alive = Liveliness(session, run_id)
        out = Outlet(session, run_id, "plant")
        time.sleep(0.2)
        assert mon.NODE not in alive.alive()
        th = threading.Thread(
            target=lambda: result.update(
                stats=mon.attach(
                    run_id, f"save {tmp_path / 'a.rrd'}", stop=stop, duration_s=30, bus_config=node
                )
            )
        )
        th.start()
        try:
            assert alive.wait(lambda a: a == {mon.NODE}, 20)
            out.publish("clock", bm.ClockTick(tick=0, sim_ns=0), 5_000_000_000)
            out.publish("ops/events", bm.OpsEvent(kind="stop", text="end"), 5_010_000_000)
            th.join(20)
            ended_by_its_stop_event = not th.is_alive()
        finally:
            stop.set()
            th.join(20)
        assert ended_by_its_stop_event
        stats = result["stats"]
        assert (stats.received, stats.early, stats.by_topic) == (2, 0, {"ops/events": 1})
        assert alive.wait(lambda a: mon.NODE not in a, 5)
        out.close()
        alive.close()


def test_live_monitor_process_follows_a_run_on_zenoh(tmp_path):
    from bus.lifecycle import Liveliness, Outlet
    from bus.session import env_for, launcher_configs, open_session

    run_id = "montest"
    hub, node = launcher_configs()
    scenario = tmp_path / "resolved.json"
    scenario.write_text(json.dumps({"vehicle": {"model": "eelume_2020", "base_link": 5}}))
    rrd = tmp_path / "live.rrd"
    with open_session(hub) as session:
        alive = Liveliness(session, run_id)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "ops.monitor",
                "--run-id",
                run_id,
                "--scenario",
                str(scenario),
                "--rerun",
                "save",
                str(rrd),
            ],
            env={**os.environ, **env_for(node)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            end = time.monotonic() + 30
            while not alive.wait(lambda a: mon.NODE in a, 0.1):  # what the launcher's barrier would wait for
                assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            src = tmp_path / "src.mcap"
            write_run(src, run_id=run_id, n=100)
            from ops import analysis as an

            log = an.read_mcap(src)
            out = Outlet(session, run_id, "plant")
            for k in range(100):
                for suffix in ("clock", "plant/truth", "controller/telemetry", "controller/desired"):
                    msg = log.get(suffix)[k]
                    out.publish(
                        suffix,
                        codec.decode(bm.TOPICS[suffix], json.dumps(msg).encode(), suffix),
                        msg["header"]["stamp_ns"],
                    )
            out.publish("ops/events", bm.OpsEvent(kind="stop", text="end"), 100 * 10_000_000)
            stdout, stderr = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert alive.wait(lambda a: mon.NODE not in a, 5)
        alive.close()
    assert proc.returncode == 0, stderr
    assert "0 malformed" in stdout
    rows = rrd_rows(rrd)
    assert rows[("/plots/error/position", "Scalars")] == 50  # 100 ticks at 100 Hz, plotted at 50 Hz
    assert rows[("/world/robot/link3", "Transform3D")] == 20 and rows[("/events", "TextLog")] == 1


def test_ops_replay_cli_and_default_save_path(tmp_path):
    from ops import cli

    write_run(tmp_path / "run.mcap", n=50)
    stats = mon.replay(tmp_path / "run.mcap", sink="save", target="")  # the CLI's call: save, no path
    assert int(stats) == 0 and stats.by_topic["controller/telemetry"] == 50
    assert rrd_rows(tmp_path / "run.rrd")[("/plots/error/position", "Scalars")] == 50
    rrd = tmp_path / "cli.rrd"
    assert cli.main(["replay", str(tmp_path / "run.mcap"), "--rerun", f"save={rrd}"]) == 0
    assert rrd_rows(rrd)[("/world/robot/link9", "Transform3D")] == 50
    assert mon.main(["--replay", str(tmp_path / "missing.mcap"), "--rerun", "save", str(rrd)]) == 2


def test_replayed_link_transforms_are_the_logged_link_poses_on_both_timelines(tmp_path):
    """`rerun rrd print -vvv` of a replayed log of the real plant: per link, one Transform3D row per truth
    message, at its tick and sim time, equal to the logged pose (to float32)."""
    from log_helpers import write_plant_log

    truths = write_plant_log(tmp_path / "run.mcap", n=30)
    rrd = tmp_path / "p.rrd"
    mon.replay(tmp_path / "run.mcap", sink=f"save {rrd}")
    out = subprocess.run(
        [RERUN, "rrd", "print", "-vvv", str(rrd)], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    row = re.compile(r"┆ P(?:T([0-9.]+)S|0D)\s*┆ (\d+)\s*┆ \[\[([^\]]+)\]\]\s*┆ \[\[([^\]]+)\]\]")
    for link in (1, 5, 9):
        start = out.index(f"- /world/robot/link{link} - ")
        chunk = out[start : out.index("Chunk(", start + 10)]
        rows = row.findall(chunk)
        assert [int(r[1]) for r in rows] == [t["tick"] for t in truths]
        for (sim, _tick, q, p), truth in zip(rows, truths, strict=True):
            assert float(sim or 0) == pytest.approx(truth["header"]["stamp_ns"] * 1e-9, abs=1e-9)
            np.testing.assert_allclose(
                [float(x) for x in q.split(",")], truth["link_quaternion"][link - 1], atol=1e-6
            )
            np.testing.assert_allclose(
                [float(x) for x in p.split(",")], truth["link_position"][link - 1], atol=1e-6
            )
