"""The `ops` flags for scripts: ``--version``, ``--json`` on scenarios/check/analyze (one JSON document on
stdout, the same exit codes), and the thesis's law abbreviations accepted in ``--controller`` and scenario
files."""

from __future__ import annotations

import json
from importlib.metadata import version

import pytest
from log_helpers import write_plant_log

from bus.config import ConfigError
from controller.config import LAWS, ControllerConfig, canonical_law
from ops import cli
from ops import scenario as sc


def _json(capsys, argv, code=0):
    assert cli.main(argv) == code
    return json.loads(capsys.readouterr().out)


def test_version_is_the_installed_package_s(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"ops (aiauv-rig) {version('aiauv-rig')}"


def test_scenarios_json_lists_every_scenario_file(capsys):
    got = _json(capsys, ["scenarios", "--json"])["scenarios"]
    assert [r["name"] for r in got] == sorted(f.stem for f in sc.SCENARIO_DIR.glob("*.toml"))
    assert [r["name"] for r in got if r["default"]] == [sc.DEFAULT_SCENARIO]
    assert all(r["valid"] and r["description"] for r in got)


def test_check_json_gives_the_resolved_scenario_or_the_key_at_fault(capsys):
    got = _json(capsys, ["check", sc.DEFAULT_SCENARIO, "--json", "--seed", "7"])
    assert got["ok"] and got["scenario"] == sc.DEFAULT_SCENARIO
    assert got["resolved"]["scenario"]["seed"] == 7
    got = _json(capsys, ["check", sc.DEFAULT_SCENARIO, "--json", "--set", "mocap.latncy_s=1"], code=2)
    assert not got["ok"] and got["key"] == "mocap.latncy_s" and "latncy_s" in got["error"]


def test_analyze_json_is_the_metrics_of_each_run(capsys, tmp_path):
    write_plant_log(tmp_path / "a" / "run.mcap", n=30)
    write_plant_log(tmp_path / "b" / "run.mcap", n=50)
    got = _json(capsys, ["analyze", str(tmp_path / "a"), str(tmp_path / "b"), "--no-report", "--json"])
    assert [r["run"] for r in got["runs"]] == [str(tmp_path / "a"), str(tmp_path / "b")]
    for r in got["runs"]:  # the same numbers as metrics.json, which analyze wrote beside the log
        assert r["metrics"] == json.loads((tmp_path / r["run"] / "metrics.json").read_text())
    assert (
        got["runs"][1]["metrics"]["integrity"]["matched_samples"]
        > got["runs"][0]["metrics"]["integrity"]["matched_samples"]
    )
    assert "|" in got["comparison_markdown"]  # two runs: a comparison table
    assert cli.main(["analyze", str(tmp_path / "none"), "--json"]) == 2


@pytest.mark.parametrize(
    "name,law",
    [
        ("AGSTA", "gsta_adaptive"),
        ("agsta", "gsta_adaptive"),
        ("STA", "sta_adaptive"),
        ("Gsta", "gsta"),
        ("PID", "pid"),
        ("smc", "smc"),
        ("FL", "fl"),
        ("gsta_adaptive", "gsta_adaptive"),
    ],
)
def test_thesis_abbreviations_name_the_laws(name, law):
    assert canonical_law(name) == law
    assert ControllerConfig.from_mapping({"law": name, "preset": ""}).law == law
    s = sc.load(sc.DEFAULT_SCENARIO, {"controller.law": name})  # as --controller NAME
    assert s.configs["controller"].law == law and s.resolved()["controller"]["law"] == law
    if s.configs["controller"].preset:  # the law's own preset was picked, as for the full name
        full = sc.load(sc.DEFAULT_SCENARIO, {"controller.law": law})
        assert s.configs["controller"].preset == full.configs["controller"].preset


@pytest.mark.parametrize("name", ["AGSTA", "agsta", "AGsta"])
def test_a_scenario_file_may_name_the_law_as_the_thesis_does(name, tmp_path):
    text = (sc.SCENARIO_DIR / f"{sc.DEFAULT_SCENARIO}.toml").read_text()
    assert 'law = "gsta_adaptive"' in text
    f = tmp_path / "s.toml"
    f.write_text(text.replace('law = "gsta_adaptive"', f'law = "{name}"'))
    s = sc.load(f)
    assert s.configs["controller"].law == s.resolved()["controller"]["law"] == "gsta_adaptive"


def test_an_unknown_law_is_refused_naming_the_key():
    assert set(LAWS) == {canonical_law(n) for n in ("AGSTA", "STA", "GSTA", "PID", "SMC", "FL")}
    with pytest.raises(ConfigError) as err:
        sc.load(sc.DEFAULT_SCENARIO, {"controller.law": "LQR", "controller.preset": ""})
    assert err.value.key == "controller.law"
