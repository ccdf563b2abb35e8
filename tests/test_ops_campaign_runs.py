"""ops campaign on the real rig (Zenoh on loopback, real processes, real MCAP): a 4-run campaign (2 laws x 2
seeds, 1.5 s of sim of inspection_2020_short) plus a run that fails late (a gain the controller refuses when
it starts, which the scenario check cannot see) with the local executor, interrupted by SIGINT after its
first finished run and restarted (only the missing runs run again); each row of campaign.csv equals
`ops analyze` of its run; `ops analyze CAMPAIGN_DIR` rebuilds the table from the run directories alone; the
same 4 runs on a Dask LocalCluster of 2 worker processes (run directories returned as bytes) give the same
numbers."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ops import campaign, campaign_report, cli

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BASE = """[campaign]
name = "tiny"
description = "2 laws x 2 seeds, short runs"
scenario = "inspection_2020_short"
duration_s = 1.5
seeds = [1, 2]
thesis = ["6.5", "6.6"]

[matrix]
controller = ["gsta_adaptive", "pid"]
"""
FAILING = """
[[campaign.runs]]
controller = "gsta_adaptive"
seed = 1
"controller.gains.k1_0" = -1.0
"""


RACES = ("exited early (code 0)", campaign.INCOMPLETE)
"""What a loaded host (load average 12-16 on 2 cores seen) does to the rig at a run's end, not the
campaign's doing: a node's clean exit seen before the last clock messages (ops.launcher.Supervisor's 0.1 s
grace), or a recorder that fell behind and lost the last ticks (the campaign records that run failed). A
restart redoes such a run, as it would for a user."""


def _raced(reasons) -> bool:
    reasons = list(reasons)
    return bool(reasons) and all(any(r in reason for r in RACES) for reason in reasons)


def _completed(runs: Path) -> dict[str, float]:
    """run id -> mtime of metrics.json of every completed run directory."""
    return {
        rd.name: (rd / "metrics.json").stat().st_mtime_ns for rd in runs.glob("*") if campaign.is_complete(rd)
    }


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign")
    f = d / "tiny.toml"
    f.write_text(BASE + FAILING)
    out = d / "out"
    argv = [sys.executable, "-m", "ops", "campaign", str(f), "--workers", "2", "--out", str(out)]
    runs = out / "tiny" / campaign.RUNS
    # SIGINT as from a terminal's Ctrl-C, whatever this test process inherited (a background job ignores it)
    p = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    end = time.monotonic() + 150
    while not _completed(runs) and time.monotonic() < end and p.poll() is None:
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    first_out, first_err = p.communicate(timeout=90)
    first = {
        "rc": p.returncode,
        "out": first_out,
        "err": first_err,
        "completed": _completed(runs),
        "left": sorted(rd.name for rd in runs.glob("*") if not campaign.is_complete(rd)),
    }
    second = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=300)
    final = second
    if any(r in second.stderr for r in RACES):  # see RACES
        final = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=300)
    return {"dir": out / "tiny", "first": first, "second": second, "final": final}


def _rows(directory: Path) -> dict[str, dict[str, str]]:
    with open(directory / "campaign.csv", newline="") as fh:
        return {r["run_id"]: r for r in csv.DictReader(fh)}


def _same(cell: str, value: float) -> bool:
    return (cell == "" and math.isnan(value)) or float(cell) == value


def test_interrupted_then_restarted_runs_only_the_missing_runs(local):
    first, second, directory = local["first"], local["second"], local["dir"]
    assert first["rc"] == 130, first["err"][-2000:]
    assert "interrupted" in first["err"] and first["out"].strip().splitlines()[-1] == str(directory)
    done_before = first["completed"]
    assert 1 <= len(done_before) < 5
    # the restart: what had completed is not run again (its files untouched); the rest runs
    assert f"({len(done_before)} already completed, {5 - len(done_before)} to run" in second.stderr
    started = [line.split()[1] for line in second.stderr.splitlines() if line.startswith("  start ")]
    assert len(started) == 5 - len(done_before) and not set(started) & set(done_before)
    for run_id, mtime in done_before.items():
        assert (directory / campaign.RUNS / run_id / "metrics.json").stat().st_mtime_ns == mtime
    # what the interrupt left unfinished was set aside (kept), then redone
    attempts = sorted((directory / campaign.ATTEMPTS).glob("*")) if first["left"] else []
    assert [a.name.rsplit(".", 1)[0] for a in attempts] == first["left"]
    for a in attempts:
        assert (campaign.read_result(a) or {"status": "interrupted"})["status"] == "interrupted"
    assert second.stdout.strip().splitlines()[-1] == str(directory)


def test_a_failing_run_is_recorded_failed_and_the_others_complete(local):
    second, directory = local["final"], local["dir"]
    assert second.returncode == 1, second.stderr[-2000:]
    rows = _rows(directory)
    assert len(rows) == 5
    failed = [r for r in rows.values() if r["status"] != "completed"]
    assert len(failed) == 1 and failed[0]["status"] == "failed"
    assert "controller" in failed[0]["reason"] and failed[0]["controller.gains.k1_0"] == "-1.0"
    assert f"run {failed[0]['run_id']} failed: " in second.stderr
    assert {(r["controller"], r["seed"]) for r in rows.values() if r["status"] == "completed"} == {
        ("gsta_adaptive", "1"),
        ("gsta_adaptive", "2"),
        ("pid", "1"),
        ("pid", "2"),
    }
    md = (directory / "campaign.md").read_text()
    assert "4 completed, 1 failed" in md and "## Table 6.5" in md and "## Table 6.6" in md
    for png in ("summary_boxes.png", "table_6_5_0_bars.png", "table_6_6_1_boxes.png"):
        assert (directory / "plots" / png).stat().st_size > 1000


def test_each_row_equals_ops_analyze_of_its_run_and_the_table_rebuilds_from_the_runs(local, capsys):
    directory = local["dir"]
    before = (directory / "campaign.csv").read_text()
    rows = _rows(directory)
    for run_id, row in rows.items():
        if row["status"] != "completed":
            continue
        run = directory / campaign.RUNS / run_id
        assert cli.main(["analyze", str(run), "--no-report"]) == 0
        flat = campaign_report.flat_metrics(json.loads((run / "metrics.json").read_text()))
        assert len(flat) > 30
        for key, value in flat.items():
            assert _same(row[key], value), (run_id, key, row[key], value)
        assert float(row["position_rmse"]) >= 0 and float(row["thrust_rms"]) > 0
    for name in ("campaign.csv", "campaign.md"):
        (directory / name).unlink()
    assert cli.main(["analyze", str(directory)]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(directory)
    assert (directory / "campaign.csv").read_text() == before


def test_dask_local_cluster_gives_the_same_numbers(local, tmp_path):
    pytest.importorskip("distributed", reason="the [cluster] extra (dask[distributed]) is not installed")
    import io

    c = campaign.parse(__import__("tomllib").loads(BASE))
    assert len(c.runs) == 4
    err = io.StringIO()
    res = campaign.run_campaign(c, tmp_path / "tiny", workers=2, executor="dask", storage="bytes", out=err)
    if _raced(reason for _, reason in res.failed):  # see RACES
        res = campaign.run_campaign(
            c, tmp_path / "tiny", workers=2, executor="dask", storage="bytes", out=err
        )
    assert res.exit_code == 0 and res.completed + res.skipped == 4, err.getvalue()
    assert "executor dask, storage bytes" in err.getvalue()
    ours, theirs = _rows(tmp_path / "tiny"), _rows(local["dir"])
    assert set(ours) <= set(theirs)  # the same resolved scenarios: the same run ids
    for run_id, row in ours.items():
        assert (
            row["status"] == "completed"
            and (tmp_path / "tiny" / campaign.RUNS / run_id / "run.mcap").is_file()
        )
        for key in campaign_report.MAIN + (
            "position_max",
            "orientation_max",
            "joints_max",
            "matched_samples",
        ):
            assert row[key] == theirs[run_id][key], (run_id, key)
