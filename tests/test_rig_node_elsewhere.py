"""A node started on its own (issue 12): `ops run --without controller` starts the rest and waits; `ops node
controller --run RUN --connect ENDPOINT`, in another process with only a copy of the run's scenario and the
controller's credentials (as on another computer), joins the run's router; the run completes and records the
controller's messages, every tick of them. A node with no credentials or no scenario is refused by name."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rig_helpers import Log

pytestmark = pytest.mark.slow
OPS = [sys.executable, "-m", "ops"]


def test_the_controller_joins_from_elsewhere_and_the_run_completes(tmp_path):
    out = tmp_path / "runs"
    run = subprocess.Popen(
        [
            *OPS,
            "run",
            "inspection_2020_short",
            "--duration",
            "2",
            "--out",
            str(out),
            "--no-report",
            "--quiet",
            "--without",
            "controller",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        end = time.monotonic() + 60
        while not list(out.glob("*/bus.json")):
            assert time.monotonic() < end and run.poll() is None, run.communicate()
            time.sleep(0.05)
        run_dir = next(out.glob("*/bus.json")).parent
        # "another computer": a directory with only the resolved scenario and the controller's credentials
        there = tmp_path / "host_b" / run_dir.name
        (there / "access").mkdir(parents=True, mode=0o700)
        shutil.copy2(run_dir / "scenario.json", there)
        shutil.copy2(run_dir / "access" / "controller.json", there / "access")
        endpoint = json.loads((run_dir / "bus.json").read_text())["connect"][0]
        assert not (run_dir / "logs" / "controller.log").exists()  # not started here
        missing = subprocess.run(
            [*OPS, "node", "controller", "--run", str(tmp_path / "nowhere"), "--connect", endpoint],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert missing.returncode == 2 and "no resolved scenario" in missing.stderr
        node = subprocess.run(
            [*OPS, "node", "controller", "--run", str(there), "--connect", endpoint],
            capture_output=True,
            text=True,
            timeout=180,
            cwd=tmp_path,
        )
        _, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert node.returncode == 0, node.stdout + node.stderr
    assert run.returncode == 0, err
    assert "waiting for controller" in err and f"--connect {endpoint}" in err
    log = Log(run_dir / "run.mcap")
    ticks = [m.tick for m in log.decoded("controller/desired")]
    assert ticks == list(range(201))
    assert {m.header.source for m in log.decoded("controller/desired")} == {"controller"}
    notes = [e.text for e in log.events("info", "controller") if e.text.startswith("bus settings")]
    assert not [e for e in log.events("info", "plant_emulator") if e.text.startswith("bus settings")]
    assert notes and "AIAUV_ZENOH_CREDENTIALS=" in notes[0] and f"AIAUV_ZENOH_CONNECT={endpoint}" in notes[0]


def test_a_node_without_its_credentials_is_refused_by_name(tmp_path):
    (tmp_path / "r1").mkdir()
    (tmp_path / "r1" / "scenario.json").write_text("{}")
    p = subprocess.run(
        [*OPS, "node", "controller", "--run", str(tmp_path / "r1"), "--connect", "tcp/127.0.0.1:9"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "access/controller.json" in p.stderr
    p = subprocess.run(
        [*OPS, "estop", str(Path(tmp_path / "no-such-run"))], capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2 and "no run at" in p.stderr
