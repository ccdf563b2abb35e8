"""`ops` on bad input as a new user meets it (issue 11), real processes: each case a clear message naming
the thing at fault and the documented exit code (0 ok, 1 run failed, 2 bad input)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from test_ops_mcapfile import _foreign

from ops import cli

ROOT = Path(__file__).resolve().parents[1]


def ops(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "ops", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def test_rerun_takes_one_word_so_the_scenario_after_it_stays_the_scenario():
    args = cli.parser().parse_args(["run", "--rerun", "save", "inspection_2020"])
    assert args.scenario == "inspection_2020" and cli._rerun(args.rerun) == ("save", "")
    args = cli.parser().parse_args(["run", "inspection_2020", "--rerun", "save=/tmp/x.rrd"])
    assert cli._rerun(args.rerun) == ("save", "/tmp/x.rrd")
    assert cli._rerun("connect=rerun+http://127.0.0.1:9876/proxy") == (
        "connect",
        "rerun+http://127.0.0.1:9876/proxy",
    )
    for bad in ("save=", "spawn=a", "keep"):
        with pytest.raises(cli.ConfigError, match="--rerun"):
            cli._rerun(bad)


@pytest.fixture
def bad_logs(tmp_path):
    (tmp_path / "text.mcap").write_text("not a log\n")
    _foreign(tmp_path / "foreign.mcap")
    return {
        "missing": (tmp_path / "missing.mcap", "no such file"),
        "not mcap": (tmp_path / "text.mcap", "not an MCAP file"),
        "foreign": (tmp_path / "foreign.mcap", "not a log of this rig"),
    }


@pytest.mark.parametrize("command", ["analyze", "replay"])
def test_analyze_and_replay_of_a_missing_foreign_or_non_mcap_file_exit_2(bad_logs, command, tmp_path):
    for path, why in bad_logs.values():
        extra = ["--rerun", f"save={tmp_path / 'x.rrd'}"] if command == "replay" else ["--no-report"]
        r = ops(command, path, *extra, timeout=60)
        assert r.returncode == 2, (command, path, r.stderr)
        assert why in r.stderr and str(path.name) in r.stderr and "Traceback" not in r.stderr


def test_monitor_of_a_mistyped_or_finished_run_exits_2(tmp_path):
    r = ops(
        "monitor",
        "no_such_run-20260101-000000-abcd",
        "--runs",
        tmp_path,
        "--rerun",
        f"save={tmp_path / 'm.rrd'}",
        timeout=60,
    )
    assert r.returncode == 2 and "is not live" in r.stderr, r.stderr
    finished = tmp_path / "done-20260101-000000-abcd"
    finished.mkdir()
    (finished / "status.json").write_text(json.dumps({"ok": True, "reason": "completed"}))
    r = ops("monitor", finished, "--rerun", f"save={tmp_path / 'm.rrd'}", timeout=60)
    assert r.returncode == 2 and "has finished" in r.stderr and "ops replay" in r.stderr


def test_an_unwritable_out_is_refused_before_anything_starts(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for out in (blocker / "runs", "/proc/aiauv-runs"):
        r = ops("run", "--duration", "1", "--out", out, timeout=60)
        assert r.returncode == 2 and "--out" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_run_whose_analysis_fails_exits_1(tmp_path, monkeypatch, capsys):
    from ops import analysis

    def broken(*_a, **_k):
        raise RuntimeError("the analysis broke")

    monkeypatch.setattr(analysis, "analyze", broken)
    rc = cli.main(["run", "inspection_2020_short", "--duration", "0.5", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "analysis failed" in err and "completed" in err
    status = json.loads(next(tmp_path.glob("*/status.json")).read_text())
    assert status["ok"]  # the run itself went well; what it measured could not be read
