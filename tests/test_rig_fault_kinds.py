"""The scripted, seeded fault kinds (issue 11) in a real lockstep `ops run`: each acts in its window of sim
time, as read back from the MCAP (thruster stuck at a command and reversed, robot sensors and mocap frozen,
mocap outliers, a joint's torque limited, a current step), each is announced on ops/events where it starts and
ends, and the report lists and shades them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ops import analysis as an

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow
FAULTS = (
    "["
    + ", ".join(
        [
            '{kind = "thruster_stuck", index = 0, value = 60.0, at_s = 0.5, duration_s = 0.5}',
            '{kind = "thruster_reversed", index = 1, at_s = 1.0, duration_s = 0.5}',
            '{kind = "sensor_freeze", at_s = 1.5, duration_s = 0.3}',
            '{kind = "mocap_frozen", at_s = 1.0, duration_s = 0.3}',
            '{kind = "mocap_outliers", value = 0.5, at_s = 2.0, duration_s = 0.2}',
            '{kind = "joint_torque_limited", index = 2, value = 0.0, at_s = 2.3, duration_s = 0.5}',
            '{kind = "current_step", value = 0.3, at_s = 2.5}',
        ]
    )
    + "]"
)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("kinds")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "--duration",
            "3",
            "--out",
            str(out),
            "--quiet",
            "--set",
            f"faults.events={FAULTS}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    return run_dir, an.read_mcap(run_dir / "run.mcap")


def _window(msgs, lo, hi):
    return [m for m in an._by_tick(msgs) if lo <= m["tick"] * 0.01 < hi]


def test_thrusters_stuck_and_reversed(run):
    _, log = run
    truth = log.get("plant/truth")
    stuck = np.array([m["thrust"][0] for m in _window(truth, 0.8, 1.0)])
    assert np.ptp(stuck) < 1e-6 * max(1.0, abs(stuck).max()) and abs(stuck).max() > 1.0  # held at one force
    cmds = {m["tick"]: m for m in log.get("driver/command")}
    rev = [(m["thrust"][1], cmds[m["tick"] - 1]["thruster_command"][1]) for m in _window(truth, 1.2, 1.5)]
    strong = [(f, u) for f, u in rev if abs(u) > 0.5 and abs(f) > 1e-6]
    assert strong and all(np.sign(f) == -np.sign(u) for f, u in strong)


def test_sensors_and_mocap_frozen_and_outliers(run):
    _, log = run
    sens = _window(log.get("robot/sensors"), 1.5, 1.8)
    assert len(sens) >= 25 and all(
        m["q"] == sens[0]["q"] and m["sample_ns"] == sens[0]["sample_ns"] for m in sens
    )
    assert _window(log.get("robot/sensors"), 1.8, 1.9)[-1]["q"] != sens[0]["q"]  # live again after
    frozen = [m for m in _window(log.get("mocap/pose"), 1.02, 1.3) if m["valid"]]
    assert len(frozen) > 20 and all(m["position"] == frozen[0]["position"] for m in frozen)
    truth = {m["tick"]: m for m in log.get("plant/truth")}
    off = [
        np.linalg.norm(np.subtract(m["position"], truth[m["tick"]]["position"]))
        for m in _window(log.get("mocap/pose"), 2.0, 2.2)
        if m["valid"]
    ]
    assert off and min(off) > 0.4 and max(off) < 0.6  # 0.5 m outliers (plus the frames' latency)


def test_joint_torque_limited(run):
    _, log = run
    torques = [m["joint_torque"][2] for m in _window(log.get("plant/truth"), 2.35, 2.8)]
    assert torques and max(map(abs, torques)) < 1e-9


def test_each_fault_announced_at_start_and_end_and_shaded_in_the_report(run):
    run_dir, log = run
    ev = [json.loads(m["text"]) for m in log.get("ops/events") if m["kind"] == "fault"]
    starts = sorted(e["kind"] for e in ev if e["phase"] == "start")
    ends = sorted(e["kind"] for e in ev if e["phase"] == "end")
    assert len(starts) == 7 and len(ends) == 6 and "current_step" not in ends  # duration 0: to the end
    text = (run_dir / "report" / "report.md").read_text()
    assert "fault `thruster_stuck` from 0.5 s to 1 s (shaded on the plots)" in text
    assert "fault `current_step` from 2.5 s to the end" in text
