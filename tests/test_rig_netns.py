"""The controller on "another computer" (issue 12): in its own Linux network namespace, reachable only over a
veth pair with addresses from 198.18.0.0/15 (the range set aside for test networks), made by the test and
torn down after it; the rest of the rig in the default namespace (`ops run --without controller` with the
router on the veth address, `ops node controller` inside the namespace). Lockstep: the same recorded
payloads as the one-namespace run. Real time: the run completes, with the controller's input ages measured.
Skipped, with the reason, where it is not root or has no `ip`."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from rig_helpers import WALL_CLOCK_FIELDS, Log

pytestmark = pytest.mark.slow
OPS = [sys.executable, "-m", "ops"]
HOST_A, HOST_B = "198.18.0.1", "198.18.0.2"
if os.geteuid() != 0:
    pytest.skip("network namespaces need root (ip netns)", allow_module_level=True)
if shutil.which("ip") is None:
    pytest.skip("no `ip` (iproute2) on this machine", allow_module_level=True)


def sh(*argv: str) -> None:
    subprocess.run(argv, check=True, capture_output=True, text=True)


@pytest.fixture(scope="module")
def netns():
    tag = uuid.uuid4().hex[:6]
    ns, va, vb = f"aiauv-{tag}", f"va{tag}", f"vb{tag}"
    try:
        sh("ip", "netns", "add", ns)
        sh("ip", "link", "add", va, "type", "veth", "peer", "name", vb)
        sh("ip", "link", "set", vb, "netns", ns)
        sh("ip", "addr", "add", f"{HOST_A}/30", "dev", va)
        sh("ip", "link", "set", va, "up")
        sh("ip", "netns", "exec", ns, "ip", "addr", "add", f"{HOST_B}/30", "dev", vb)
        sh("ip", "netns", "exec", ns, "ip", "link", "set", vb, "up")
        sh("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
    except subprocess.CalledProcessError as exc:
        subprocess.run(["ip", "link", "del", va], capture_output=True)
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        pytest.skip(f"cannot make a network namespace here: {exc.stderr.strip()}")
    yield ns
    subprocess.run(["ip", "link", "del", va], capture_output=True)
    subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def run_split(ns: str, out: Path, *args: str) -> Path:
    """`ops run --without controller` here, `ops node controller` in namespace `ns`; the run directory."""
    from bus.session import free_port

    port = free_port(HOST_A)
    argv = [
        *OPS,
        "run",
        "inspection_2020_short",
        "--out",
        str(out),
        "--no-report",
        "--quiet",
        "--without",
        "controller",
        "--set",
        f'bus.listen=["tcp/{HOST_A}:{port}"]',
        *args,
    ]
    run = subprocess.Popen(
        argv,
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
        assert json.loads((run_dir / "bus.json").read_text())["connect"] == [f"tcp/{HOST_A}:{port}"]
        node = subprocess.run(
            [
                "ip",
                "netns",
                "exec",
                ns,
                *OPS,
                "node",
                "controller",
                "--run",
                str(run_dir),
                "--connect",
                f"tcp/{HOST_A}:{port}",
            ],
            capture_output=True,
            text=True,
            timeout=240,
        )
        _, err = run.communicate(timeout=180)
    finally:
        if run.poll() is None:
            run.kill()
    assert node.returncode == 0, node.stdout + node.stderr
    assert run.returncode == 0, err
    return run_dir


def payloads(log: Log, suffix: str) -> list[dict]:
    out = []
    for m in log.by_suffix.get(suffix, ()):
        d = json.loads(m.data)
        for f in WALL_CLOCK_FIELDS.get(suffix, ()):
            d.pop(f, None)
        out.append(d)
    return out


def test_lockstep_across_the_link_records_the_same_payloads(netns, tmp_path):
    from bus.messages import TOPICS

    split = Log(run_split(netns, tmp_path / "split", "--duration", "2") / "run.mcap")
    one = subprocess.run(
        [
            *OPS,
            "run",
            "inspection_2020_short",
            "--duration",
            "2",
            "--out",
            str(tmp_path / "one"),
            "--no-report",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert one.returncode == 0, one.stderr
    local = Log(next((tmp_path / "one").glob("*/run.mcap")))
    for suffix in set(TOPICS) - {"ops/events", "ops/control"}:  # events: wall-clock counters and stamps
        a, b = payloads(split, suffix), payloads(local, suffix)
        assert a and a == b, f"{suffix}: the controller across the link changed the payloads"


def test_real_time_across_the_link_runs_with_input_ages_measured(netns, tmp_path):
    run_dir = run_split(netns, tmp_path / "rt", "--mode", "realtime", "--duration", "3")
    log = Log(run_dir / "run.mcap")
    tel = log.decoded("controller/telemetry")
    assert len(tel) > 200
    ages = (
        np.array([m.input_age_ns["robot/sensors"] for m in tel if "robot/sensors" in m.input_age_ns]) * 1e-6
    )
    assert len(ages) > 200 and np.all(np.isfinite(ages))
    # measured: this period's sensors (< 2 ms) on a quiet host, the previous period's (~10.7 ms) when the two
    # hops through the router take longer than the controller's 2 ms phase; more than 3 periods is broken
    assert 0.0 <= np.median(ages) < 30.0, np.median(ages)
    offsets = [e.text for e in log.events("info") if e.text.startswith("clock offsets")]
    assert offsets and "controller" in offsets[0]
