"""Runs that say how they went (issue 11): `ops.analysis.health` marks a run "degraded", with the first
instant of each finding, when the robot diverged, left the tracked volume, saturated its thrusters, or when
inputs were refused; `ops run` writes it to status.json and the report, `--strict` makes it exit 1. The
synthetic logs are real MCAP files from the recorder's McapLog; the last test is a real run into which a
hostile publisher puts malformed commands."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_ops_analysis import PERIOD, _hdr, write_run

from bus import codec, keys
from bus import messages as bm
from ops import analysis as an

ROOT = Path(__file__).resolve().parents[1]


def _driver(log, run_id, n, saturated_from=None):
    for k in range(n):
        u = 100.0 if saturated_from is not None and k >= saturated_from else 10.0
        cmd = bm.DriverCommand(
            header=_hdr(k, k, "thruster_driver"),
            tick=k,
            thruster_command=[u] + [0.0] * 9,
            joint_torque=[0.0] * 8,
            joint_reference=[0.0] * 8,
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )
        log.write(keys.key(run_id, "driver/command"), codec.encode(cmd), recv_ns=k)


def test_a_clean_run_is_completed(tmp_path):
    log = write_run(tmp_path / "run.mcap", n=200, finish=False)
    _driver(log, "ana", 200)
    log.finish()
    h = an.health(an.read_mcap(tmp_path / "run.mcap"))
    assert h["status"] == "completed" and h["findings"] == []


def test_saturation_volume_exit_and_refused_inputs_make_it_degraded_with_first_instants(tmp_path):
    log = write_run(tmp_path / "run.mcap", n=200, finish=False, mocap_invalid=())
    _driver(log, "ana", 200, saturated_from=120)  # 40 % of the ticks at +100
    for k in (150, 151):
        m = bm.MocapPose(
            header=_hdr(500 + k, k, "mocap"),
            tick=k,
            frame=k,
            sample_ns=round(k * PERIOD * 1e9),
            valid=False,
            position=[0.0] * 3,
            quaternion=[0.0, 0.0, 0.0, 1.0],
            reason="volume",
        )
        log.write(keys.key("ana", "mocap/pose"), codec.encode(m), recv_ns=k)
    perf = bm.OpsEvent(
        header=_hdr(0, 199, "controller"),
        kind="info",
        node="controller",
        text=json.dumps({"ticks": 200, "malformed": 3}),
    )
    log.write(keys.key("ana", "ops/events"), codec.encode(perf), recv_ns=199)
    log.finish()
    h = an.health(an.read_mcap(tmp_path / "run.mcap"))
    kinds = {f["kind"]: f for f in h["findings"]}
    assert h["status"] == "degraded"
    assert kinds["saturated_thrusters"]["first_s"] == pytest.approx(1.2)
    assert kinds["saturated_thrusters"]["share"] == pytest.approx(0.4)
    assert kinds["mocap_volume"]["first_s"] == pytest.approx(1.5)
    assert h["refused_inputs"] == {"controller": 3} and "controller 3" in kinds["refused_inputs"]["text"]
    assert "diverged" not in kinds


def test_divergence_is_found_at_its_first_instant(tmp_path):
    from ops.recorder import McapLog

    src = an.read_mcap(write_run(tmp_path / "a.mcap", n=200).path)
    log = McapLog(tmp_path / "b.mcap", "ana")
    for suffix in ("clock", "plant/truth", "controller/telemetry"):
        for m in src.get(suffix):
            if suffix == "plant/truth" and m["tick"] >= 130:
                m["position"][1] += 2.5  # 2.5 m off the reference from 1.3 s on
            log.write(keys.key("ana", suffix), json.dumps(m).encode(), recv_ns=m["tick"])
    log.finish()
    h = an.health(an.read_mcap(tmp_path / "b.mcap"))
    (f,) = [f for f in h["findings"] if f["kind"] == "diverged"]
    assert f["first_s"] == pytest.approx(1.3) and f["share"] == pytest.approx(70 / 200)


@pytest.mark.slow
def test_a_real_run_with_refused_inputs_is_degraded_and_strict_exits_1(tmp_path):
    from dataclasses import replace

    import zenoh

    from bus.access import credentials_path
    from bus.config import from_mapping
    from bus.session import BusConfig, open_session

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--duration",
            "4",
            "--out",
            str(tmp_path),
            "--quiet",
            "--strict",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        end = time.monotonic() + 120
        while (
            not list(tmp_path.glob("*/run.mcap"))
            or list(tmp_path.glob("*/run.mcap"))[0].stat().st_size < 5000
        ):
            assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            time.sleep(0.05)
        run_dir = next(tmp_path.glob("*/bus.json")).parent
        bus = from_mapping(BusConfig, json.loads((run_dir / "bus.json").read_text()), "bus")
        # the controller's own credentials (bus.access): its key, malformed payloads
        bus = replace(bus, credentials=str(credentials_path(run_dir, "controller")))
        with open_session(bus) as session:
            key = keys.key(run_dir.name, "controller/desired")
            time.sleep(1.0)  # a new session learns the subscribers' interests before its puts reach them
            for payload in (b"garbage", b'{"tick": 1}', b"[1, 2, 3]"):
                session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
            time.sleep(0.5)
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-3000:]
    status = json.loads((run_dir / "status.json").read_text())
    assert status["ok"] and status["status"] == "degraded"
    refused = [f for f in status["findings"] if f["kind"] == "refused_inputs"]
    assert refused and "thruster_driver 3" in refused[0]["text"], status["findings"]
    assert "DEGRADED" in err
    assert "**DEGRADED**" in (run_dir / "report" / "report.md").read_text()
