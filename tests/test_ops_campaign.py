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
