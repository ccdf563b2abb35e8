"""ops.campaign, the logic without running a rig: campaign files (every shipped one validates; errors name the
run and the key, exit 2), the runs' identity (hash of the resolved scenario), flat metrics, and the scheduler
(at most `capacity` at once; a real-time run alone) driven by a recording executor."""

from __future__ import annotations

import json
import time
import tomllib
from pathlib import Path

import pytest

from bus.config import ConfigError
from ops import campaign, campaign_report, cli, thesis_tables

TINY = {
    "campaign": {
        "name": "tiny",
        "description": "two laws, two seeds",
        "scenario": "inspection_2020_short",
        "duration_s": 1.0,
        "seeds": [1, 2],
        "thesis": ["6.5"],
    },
    "matrix": {"controller": ["gsta_adaptive", "pid"]},
}


def _with(**campaign_keys):
    raw = json.loads(json.dumps(TINY))
    raw["campaign"].update(campaign_keys)
    return raw


def test_every_shipped_campaign_validates_and_covers_its_tables():
    files = sorted(campaign.CAMPAIGN_DIR.glob("*.toml"))
    names = {f.stem for f in files}
    for group in (
        "thesis_5_2_5_5",
        "thesis_5_7_5_10",
        "thesis_6_5_6_6",
        "thesis_6_7_6_8",
        "thesis_7_6_7_7",
        "thesis_7_12_7_13",
        "seeds",
    ):
        assert group in names
    for f in files:
        c = campaign.load(f)  # raises on any run's bad key
        assert c.name == f.stem and c.runs
        assert "issue 10" in c.description  # the fidelity issue refines the contents
        for ref in c.thesis:
            thesis_tables.parse_ref(ref)
        # every law the campaign runs is a row of the tables it stands beside (or no table at all)
        for ref in c.thesis:
            table, _ = thesis_tables.parse_ref(ref)
            filt = c.where.get(ref, {})
            laws = {
                r.resolved["controller"]["law"]
                for r in c.runs
                if all(r.values.get(k) == v for k, v in filt.items())
            }
            assert laws and {thesis_tables.algorithm_of(law) for law in laws} <= set(table.algorithms), (
                f,
                ref,
            )
    seeds = campaign.load("seeds")
    assert len(seeds.runs) == 20 and len({r.seed for r in seeds.runs}) == 20
    assert {r.resolved["plant"]["profile"] for r in seeds.runs} == {"lab"}
    assert {r.resolved["controller"]["law"] for r in seeds.runs} == {"gsta_adaptive"}
    five = campaign.load("thesis_5_7_5_10")
    assert {r.resolved["plant"]["profile"] for r in five.runs} == {"lab"}
    assert {r.resolved["controller"]["preset"][:9] for r in five.runs} == {
        "table_3_2",
        "table_4_2",
        "table_5_6",
    }


def test_the_product_times_seeds_plus_extra_entries():
    raw = _with(runs=[{"controller": "sta_adaptive", "seed": 7}, {"controller": "gsta"}])
    c = campaign.parse(raw)
    assert len(c.runs) == 2 * 2 + 1 + 2
    assert [(r.values["controller"], r.seed) for r in c.runs] == [
        ("gsta_adaptive", 1),
        ("gsta_adaptive", 2),
        ("pid", 1),
        ("pid", 2),
        ("sta_adaptive", 7),
        ("gsta", 1),
        ("gsta", 2),
    ]
    pid = c.runs[2].resolved
    assert pid["controller"]["law"] == "pid" and pid["controller"]["preset"] == "table_6_4"  # preset_for
    assert pid["scenario"]["duration_s"] == 1.0 and pid["scenario"]["seed"] == 1
    assert len({r.run_id for r in c.runs}) == len(c.runs)
    assert all(r.run_id.startswith("inspection_2020_short-") for r in c.runs)


def test_run_identity_is_the_resolved_scenario():
    a, b = campaign.parse(TINY), campaign.parse(TINY)
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs]
    longer = campaign.parse(_with(duration_s=2.0))
    assert not {r.run_id for r in a.runs} & {r.run_id for r in longer.runs}
    # a dotted key that changes nothing is the same run; one that changes a value is another
    same = json.loads(json.dumps(TINY))
    same["matrix"]["scenario.mode"] = ["lockstep"]
    assert [r.digest for r in campaign.parse(same).runs] == [r.digest for r in a.runs]


@pytest.mark.parametrize(
    "raw, key, words",
    [
        (_with(sedes=[1]), "campaign.sedes", "did you mean 'seeds'"),
        (_with(seeds=[]), "campaign.seeds", "non-empty"),
        (_with(seeds=[1, 1]), "campaign.seeds", "repeats"),
        (_with(thesis=["6.55"]), "campaign.thesis[0]", "not transcribed"),
        (_with(duration_s=-1), "campaign.duration_s", "> 0"),
        ({**TINY, "matrx": {}}, "matrx", "unknown section"),
        ({**TINY, "matrix": {"seed": [1, 2]}}, "matrix.seed", "campaign.seeds"),
        ({**TINY, "matrix": {"contoller": ["pid"]}}, "matrix.contoller", "not an `ops run` override"),
        ({**TINY, "matrix": {"controller": "pid"}}, "matrix.controller", "non-empty list"),
        # a bad value in one run: the run is named, then the scenario key
        (
            {**TINY, "matrix": {"mode": ["lockstep", "realtim"]}},
            "run 3 (mode=realtim seed=1)",
            "scenario.mode",
        ),
        (
            {**TINY, "matrix": {"controller.budget_s": [0.001, -1.0]}},
            "run 3 (controller.budget_s=-1.0 seed=1)",
            "controller.budget_s",
        ),
        (
            {**TINY, "matrix": {"preset": ["table_6_1", "table_6_4"]}},
            "run 3 (preset=table_6_4 seed=1)",
            "controller.preset",
        ),
        (_with(runs=[{"controller": "pid"}]), "run 5 (controller=pid seed=1)", "same scenario as run 3"),
        (_with(runs=[{"controller": ["pid"]}]), "campaign.runs[0].controller", "one value"),
    ],
)
def test_errors_name_the_run_and_the_key(raw, key, words):
    with pytest.raises(ConfigError) as err:
        campaign.parse(raw)
    assert err.value.key == key and words in str(err.value), str(err.value)


def test_cli_refuses_a_bad_campaign_with_exit_2_before_anything_runs(tmp_path, capsys):
    bad = json.loads(json.dumps(TINY))
    bad["matrix"]["observer"] = ["ekf", "hosmo", "kalman"]
    f = tmp_path / "bad.toml"
    f.write_text(_toml(bad))
    assert cli.main(["campaign", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "run 5 (controller=gsta_adaptive observer=kalman seed=1)" in err and "controller.observer" in err
    assert not (tmp_path / "out").exists()
    assert cli.main(["campaign", "no_such_campaign"]) == 2
    assert "no campaign 'no_such_campaign'" in capsys.readouterr().err


def test_campaigns_command_lists_the_shipped_ones(capsys):
    assert cli.main(["campaigns"]) == 0
    out = capsys.readouterr().out
    assert "INVALID" not in out
    for f in campaign.CAMPAIGN_DIR.glob("*.toml"):
        assert f.stem in out


def test_flat_metrics_names_the_columns_of_the_thesis_tables():
    m = {
        "tracking": {
            "position": {"rmse": 0.1, "max": 0.2, "samples": 3, "unit": "m"},
            "tasks": [{"position": {"rmse": 1.0, "max": 2.0, "unit": "m"}}],
        },
        "inputs": {"thrust": {"rms": 3.0, "max": 4.0, "unit": "N"}, "thrust_rate": {"rms": None}},
        "timing": {"compute_ms": {"p99": 0.5}, "input_age_ms": {"mocap/pose": {"p50": 1.0}}},
        "integrity": {
            "matched_samples": 3,
            "topics": {"clock": {"messages": 3}},
            "events": [],
            "mocap": {"valid_fraction": 0.9},
        },
        "run": {"period_s": 0.01, "duration_s": 1.0, "law": "pid"},
    }
    flat = campaign_report.flat_metrics(m)
    assert flat["position_rmse"] == 0.1 and flat["task1_position_max"] == 2.0 and flat["thrust_rms"] == 3.0
    assert flat["compute_ms_p99"] == 0.5 and flat["input_age_ms_mocap_pose_p50"] == 1.0
    assert flat["mocap_valid_fraction"] == 0.9 and flat["run_period_s"] == 0.01
    assert flat["thrust_rate_rms"] != flat["thrust_rate_rms"]  # null -> NaN
    assert not any(k.startswith("topics") or "unit" in k for k in flat)
    cols = {c for c, *_ in campaign_report.table_quantities(thesis_tables.get("7.6"), 0)}
    assert "task2_orientation_rmse" in cols and len(cols) == 8


class RecordingExecutor:
    """Jobs that end after `hold_s` of wall time, their overlap recorded: the scheduler's own logic."""

    name = "recording"

    def __init__(self, capacity, hold_s=0.3):
        self.capacity, self.hold_s = capacity, hold_s
        self.running, self.log = {}, []

    def submit(self, job):
        self.running[job["run_id"]] = (job, time.monotonic())
        self.log.append(("start", job["run_id"], job["resolved"]["scenario"]["mode"], len(self.running)))

    def poll(self):
        done = []
        for run_id, (job, t0) in list(self.running.items()):
            if time.monotonic() - t0 >= self.hold_s:
                del self.running[run_id]
                rd = Path(job["runs_dir"]) / run_id
                rd.mkdir(parents=True, exist_ok=True)
                result = {"run_id": run_id, "status": "failed", "reason": "recorded only", "sim_s": 0.0}
                (rd / campaign.RESULT).write_text(json.dumps(result))
                (rd / campaign.RUN_INFO).write_text(json.dumps(job["info"]))
                done.append((job, result))
        return done

    def interrupt(self):
        pass

    def close(self):
        pass


def test_real_time_runs_go_one_at_a_time_with_nothing_beside_them(tmp_path, capsys):
    raw = json.loads(json.dumps(TINY))
    raw["matrix"]["mode"] = ["realtime", "lockstep"]
    c = campaign.parse(raw)
    ex = RecordingExecutor(capacity=3)
    res = campaign.run_campaign(c, tmp_path / "c", executor=ex)
    assert res.exit_code == 1 and len(res.failed) == 8  # the recording executor's runs all "fail"
    err = capsys.readouterr().err
    assert "4 real-time run(s)" in err and "one at a time" in err
    concurrency, rt_alone = 0, True
    for _, _, mode, n in ex.log:
        concurrency = max(concurrency, n)
        rt_alone &= mode != "realtime" or n == 1
    assert concurrency == 3 and rt_alone
    # every run not completed is redone on a restart; the failed ones are set aside, not deleted
    ex2 = RecordingExecutor(capacity=2, hold_s=0.05)
    campaign.run_campaign(c, tmp_path / "c", executor=ex2)
    assert len(ex2.log) == 8 and len(list((tmp_path / "c" / campaign.ATTEMPTS).iterdir())) == 8


def _toml(raw) -> str:
    """A tiny TOML writer for the test's campaign mappings (tables of scalars and lists)."""
    out = []
    for section, body in raw.items():
        out.append(f"[{section}]")
        nested = []
        for k, v in body.items():
            if isinstance(v, list) and v and isinstance(v[0], dict):
                nested += [(k, e) for e in v]
            else:
                out.append(f'"{k}" = {json.dumps(v)}')
        for k, e in nested:
            out.append(f"[[{section}.{k}]]")
            out += [f'"{kk}" = {json.dumps(vv)}' for kk, vv in e.items()]
    text = "\n".join(out) + "\n"
    tomllib.loads(text)
    return text


def _fake_run(
    runs: Path,
    run_id: str,
    values: dict,
    seed: int,
    law: str,
    pos: float,
    thrust: float,
    status: str = "completed",
) -> None:
    """A run directory as a job leaves it (campaign_run.json, result.json, metrics.json), numbers chosen."""
    rd = runs / run_id
    rd.mkdir(parents=True)
    info = {
        "campaign": "fake",
        "thesis": ["6.5", "6.6"],
        "where": {},
        "keys": list(values),
        "index": seed,
        "values": values,
        "seed": seed,
        "label": run_id,
    }
    (rd / campaign.RUN_INFO).write_text(json.dumps(info))
    (rd / campaign.RESULT).write_text(
        json.dumps(
            {
                "status": status,
                "reason": "why" if status != "completed" else "completed",
                "sim_s": 10.0,
                "wall_s": 5.0,
            }
        )
    )
    group = {"rmse": pos, "max": 2 * pos, "unit": "m"}
    m = {
        "run": {"law": law, "observer": "ekf", "period_s": 0.01, "duration_s": 10.0},
        "tracking": {"position": group, "orientation": group, "joints": group},
        "inputs": {
            "thrust": {"rms": thrust, "max": 1.0},
            "thrust_rate": {"rms": 1.0},
            "joint_torque": {"rms": 1.0},
            "joint_torque_rate": {"rms": 1.0},
        },
    }
    if status == "completed":
        (rd / "metrics.json").write_text(json.dumps(m))


def test_the_report_puts_mean_std_ratio_and_ranking_beside_the_thesis(tmp_path):
    runs = tmp_path / campaign.RUNS
    # AGSTA: position RMSE 0.0012 and 0.0016 over two seeds (mean 0.0014 = 2 x the thesis's 0.0007);
    # PID: 0.001 (half the thesis's 0.002): ours ranks PID first, the thesis AGSTA
    _fake_run(runs, "a1", {"controller": "gsta_adaptive"}, 1, "gsta_adaptive", 0.0012, 2.0)
    _fake_run(runs, "a2", {"controller": "gsta_adaptive"}, 2, "gsta_adaptive", 0.0016, 2.0)
    _fake_run(runs, "p1", {"controller": "pid"}, 1, "pid", 0.001, 1.0)
    _fake_run(runs, "p2", {"controller": "pid"}, 2, "pid", 0.0, 0.0, status="failed")
    md = campaign_report.analyze_campaign(tmp_path).read_text()
    assert "3 completed, 1 failed" in md and "| p2 | p2 | failed | why |" in md
    assert "| AGSTA | position RMSE [m] | 0.0014 ± 0.00028 (0.0012–0.0016) | 2 | 0.0007 | 2 |" in md
    assert "| PID | position RMSE [m] | 0.001 | 1 | 0.002 | 0.5 |" in md
    assert "| position RMSE [m] | PID < AGSTA | AGSTA < PID | no |" in md
    assert "| thrust RMS [N] | PID < AGSTA | PID < AGSTA | yes |" in md
    rows = list(__import__("csv").DictReader((tmp_path / "campaign.csv").read_text().splitlines()))
    assert [r["run_id"] for r in rows] == ["a1", "p1", "a2", "p2"]
    assert {r["run_id"]: r["status"] for r in rows}["p2"] == "failed"
    assert float({r["run_id"]: r for r in rows}["a2"]["position_rmse"]) == 0.0016


def test_a_sweep_over_a_dotted_key_is_shown_over_the_grid(tmp_path):
    runs = tmp_path / campaign.RUNS
    for i, k in enumerate((1.0, 3.0, 5.0)):
        for seed in (1, 2):
            _fake_run(
                runs,
                f"k{i}s{seed}",
                {"controller.gains.k1_0": k},
                seed,
                "gsta_adaptive",
                0.001 * k + 0.0001 * seed,
                1.0,
            )
    md = campaign_report.analyze_campaign(tmp_path).read_text()
    assert (
        "## Sweep over controller.gains.k1_0" in md
        and (tmp_path / "plots" / "sweep.png").stat().st_size > 1000
    )
    assert "| AGSTA (controller.gains.k1_0=5.0) | 2 | 0.00515 ± 7.1e-05 (0.0051–0.0052)" in md
