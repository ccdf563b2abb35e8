"""The `ops` command as the operator uses it (real processes): bad scenarios are refused before anything
starts,
`ops scenarios`/`ops check` report, `ops run` of the default scenario leaves a complete run directory, and a
child killed mid-run makes `ops run` exit non-zero within 2 s, naming it, with a readable MCAP."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ops import scenario as sc
from ops.recorder import read_messages

ROOT = Path(__file__).resolve().parents[1]


def ops(*args, timeout=120, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "-m", "ops", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


def _bad_copy(tmp_path, edit) -> Path:
    text = (sc.SCENARIO_DIR / f"{sc.DEFAULT_SCENARIO}.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(edit(text))
    return path


@pytest.mark.parametrize(
    "edit,key",
    [
        (
            lambda t: (
                t.replace("latency_s", "latncy_s") if "latency_s" in t else t + "\n[faults]\nevnts = []\n"
            ),
            "faults.evnts",
        ),
        (lambda t: t.replace("duration_s = 20.0", "duration_min = 1.0"), "scenario.duration_min"),
        (lambda t: t.replace("base_link = 5", "base_link = 0"), "vehicle.base_link"),
        (lambda t: t.replace('law = "gsta_adaptive"', 'law = "gsta_adaptiv"'), "controller.law"),
        (lambda t: t.replace("yaw_deg = [0.0, 5.0]", "yaw_rad = [0.0, 0.1]"), "reference.yaw_rad"),
    ],
)
def test_bad_scenario_is_refused_before_any_process_starts(tmp_path, edit, key):
    bad = _bad_copy(tmp_path, edit)
    out_dir = tmp_path / "runs"
    r = ops("run", bad, "--out", out_dir, timeout=60)
    assert r.returncode == 2, r.stderr
    assert key in r.stderr
    assert not out_dir.exists()  # no run directory: nothing was started
    c = ops("check", bad, timeout=60)
    assert c.returncode == 2 and key in c.stderr


def test_bad_option_values_are_refused():
    r = ops("run", "--rerun", "connect=a=b", timeout=60)
    assert r.returncode == 2 and "--rerun" in r.stderr and "one URL" in r.stderr
    r = ops("run", "--rerun", "spawn=x", timeout=60)
    assert r.returncode == 2 and "--rerun" in r.stderr
    r = ops("run", "--set", "scenario.seed=-1", "--out", "/nonexistent/never", timeout=60)
    assert r.returncode == 2 and "scenario.seed" in r.stderr
    r = ops("check", "no_such_case", timeout=60)
    assert r.returncode == 2 and "no scenario 'no_such_case'" in r.stderr


def test_scenarios_lists_one_line_each():
    r = ops("scenarios", timeout=60)
    assert r.returncode == 0
    lines = r.stdout.strip().splitlines()
    assert len(lines) == len(list(sc.SCENARIO_DIR.glob("*.toml")))
    assert any(line.startswith("*" + sc.DEFAULT_SCENARIO) for line in lines)
    assert all("INVALID" not in line for line in lines)


def test_check_prints_the_resolved_summary():
    r = ops(
        "check",
        "task_priority_2016_short_links",
        "--duration",
        "12",
        "--observer",
        "truth-velocity",
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert "eelume_2016_short (controller believes eelume_2016)" in r.stdout
    assert "12 s" in r.stdout and "observer truth" in r.stdout and r.stdout.strip().endswith("ok")


@pytest.mark.slow
def test_default_run_leaves_a_complete_run_directory(tmp_path):
    r = ops("run", "--duration", "3", "--out", tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    assert run_dir.parent == tmp_path and run_dir.name.startswith(sc.DEFAULT_SCENARIO)
    for name in (
        "run.mcap",
        "scenario.json",
        "scenario.toml",
        "status.json",
        "processes.json",
        "metrics.json",
    ):
        assert (run_dir / name).is_file(), name
    for node in ("plant_emulator", "mocap_bridge", "controller", "thruster_driver", "recorder"):
        assert (run_dir / "logs" / f"{node}.log").is_file(), node
    assert (run_dir / "report").is_dir()
    resolved = json.loads((run_dir / "scenario.json").read_text())
    assert resolved["scenario"]["duration_s"] == 3.0
    ticks = [
        json.loads(m.data)["tick"] for m in read_messages(run_dir / "run.mcap") if m.topic.endswith("/clock")
    ]
    assert ticks == list(range(len(ticks))) and len(ticks) >= 300
    status = json.loads((run_dir / "status.json").read_text())
    assert status["ok"] and all(rc == 0 for rc in status["exit_codes"].values())


@pytest.mark.slow
def test_killing_a_child_mid_run_fails_the_run_naming_it(tmp_path):
    """The kill ends the 600 s run at once (the 2 s bar of a quiet host is benchmarks/bench_failover.py's)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "ops", "run", "--duration", "600", "--out", str(tmp_path), "--no-report"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 120
    mcap = None
    while time.monotonic() < deadline:
        found = list(tmp_path.glob("*/run.mcap"))
        if found and found[0].stat().st_size > 20_000:
            mcap = found[0]
            break
        time.sleep(0.2)
    assert mcap is not None, "the run never got going"
    pid = json.loads((mcap.parent / "processes.json").read_text())["mocap_bridge"]["pid"]
    t_kill = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    elapsed = time.monotonic() - t_kill
    assert proc.returncode == 1
    assert elapsed < 60.0, f"ops run took {elapsed:.2f} s to end"  # the kill ended it, not the duration
    assert "mocap_bridge killed by SIGKILL" in err
    assert len([m for m in read_messages(mcap) if m.topic.endswith("/plant/truth")]) > 10


@pytest.mark.slow
def test_a_killed_ops_run_leaves_no_orphans_and_a_finished_log(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "ops", "run", "--duration", "600", "--out", str(tmp_path), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (
        list(tmp_path.glob("*/run.mcap")) and list(tmp_path.glob("*/run.mcap"))[0].stat().st_size > 20_000
    ):
        time.sleep(0.2)
    run_dir = list(tmp_path.glob("*/run.mcap"))[0].parent
    pids = {n: v["pid"] for n, v in json.loads((run_dir / "processes.json").read_text()).items()}
    proc.kill()  # SIGKILL: the launcher gets no chance to stop anything
    proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    alive = dict(pids)
    while alive and time.monotonic() < deadline:
        for n, pid in list(alive.items()):
            try:
                os.kill(pid, 0)
                with open(f"/proc/{pid}/stat") as f:
                    if f.read().split()[2] == "Z":  # a zombie is dead (reaped by init later)
                        del alive[n]
            except (ProcessLookupError, FileNotFoundError):
                del alive[n]
        time.sleep(0.1)
    assert not alive, f"orphans left running: {alive}"
    from ops.recorder import read_summary

    assert read_summary(run_dir / "run.mcap")["messages"] > 100  # SIGTERMed, the recorder finished its file
