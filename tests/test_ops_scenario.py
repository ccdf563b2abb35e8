"""ops.scenario: every shipped scenario validates; a misspelt key, a wrong unit or an impossible value
anywhere
is refused with the dotted key named; overrides and the resolved scenario round-trip."""

from __future__ import annotations

import json
import math
import tomllib

import pytest

from bus.config import ConfigError
from ops import scenario as sc

FILES = sorted(sc.SCENARIO_DIR.glob("*.toml"))


def _raw(name: str = sc.DEFAULT_SCENARIO) -> dict:
    return tomllib.loads((sc.SCENARIO_DIR / f"{name}.toml").read_text())


def _refused(raw: dict, key: str, *words: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        sc.validate(raw)
    assert info.value.key == key, str(info.value)
    for w in words:
        assert w in str(info.value), str(info.value)
    return info.value


def test_every_design_case_has_a_scenario_file():
    names = {f.stem for f in FILES}
    assert {
        "c_shape_2016",
        "c_shape_moving_head_2016",
        "i_shape_2016",
        "complete_inspection_2016",
        "inspection_2020",
        "task_priority_2020",
        "task_priority_2016",
        "task_priority_2016_short_links",
    } <= names
    assert sc.DEFAULT_SCENARIO in names


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_shipped_scenario_validates_completely(path):
    s = sc.load(path)
    assert s.name == path.stem
    assert not s.unchecked, s.unchecked  # every section validated by its owner
    assert s.scenario.reconstruction, "numbers the thesis does not give must be marked as ours"
    assert s.scenario.thesis
    again = sc.validate(json.loads(json.dumps(s.resolved())))  # the resolved JSON is a valid scenario
    assert again.resolved() == s.resolved()


def test_scenario_cases_carry_the_thesis_numbers():
    moving = sc.load("c_shape_moving_head_2016").raw["reference"]
    assert (moving["pattern"], moving["pattern_start_s"], moving["pattern_period_s"]) == (
        "moving_head",
        50,
        50,
    )
    assert sc.load("c_shape_2016").raw["reference"]["z_m"][:3] == [-1.0, -1.0, -0.7]
    assert sc.load("i_shape_2016").raw["reference"]["z_m"][:3] == [-0.7, -0.7, -0.5]
    assert sc.load("c_shape_2016").raw["reference"]["times_s"] == [0.0, 100.0, 300.0, 450.0, 600.0]
    assert sc.load("inspection_2020").raw["reference"]["shape_angle_deg"] == 55.0
    short = sc.load("task_priority_2016_short_links")
    assert (short.vehicle.model, short.vehicle.plant) == ("eelume_2016", "eelume_2016_short")


def test_default_is_the_short_2020_inspection_headless_lockstep():
    s = sc.load(None)
    assert s.name == "inspection_2020_short" and s.scenario.mode == "lockstep"
    assert s.vehicle.model == "eelume_2020" and s.vehicle.base_link == 5
    assert s.raw["controller"]["law"] == "gsta_adaptive" and s.raw["plant"]["profile"] == "ideal"
    assert s.scenario.duration_s <= 30.0


@pytest.mark.parametrize(
    "section,key,bad,hint",
    [
        ("scenario", "duraton_s", 10.0, "did you mean 'duration_s'"),
        ("vehicle", "base_lnk", 5, "did you mean 'base_link'"),
        ("rates", "mocap_hzz", 100.0, "did you mean 'mocap_hz'"),
        ("mocap", "latncy_s", 0.01, "did you mean 'latency_s'"),
        ("controller", "presett", "table_6_1", "preset"),
        ("driver", "watchdog_timeout", 0.1, "watchdog_timeout_s"),
        ("reference", "yaw_dg", 1.0, "unknown key"),
        ("plant", "drgg", True, "unknown key"),
    ],
)
def test_misspelt_key_is_named_in_every_section(section, key, bad, hint):
    raw = _raw()
    raw.setdefault(section, {})[key] = bad
    _refused(raw, f"{section}.{key}", hint)


@pytest.mark.parametrize(
    "section,key,value",
    [
        ("scenario", "duration_min", 1.0),  # minutes: no such key, the unit is in the name
        ("mocap", "latency_ms", 20.0),
        ("reference", "yaw_rad", 0.1),  # angles are degrees in scenario files
    ],
)
def test_wrong_unit_is_an_unknown_key(section, key, value):
    raw = _raw()
    raw[section][key] = value
    _refused(raw, f"{section}.{key}", "unknown key")


@pytest.mark.parametrize(
    "dotted,value,key,words",
    [
        ("scenario.duration_s", -5.0, "scenario.duration_s", (">=",)),
        ("scenario.mode", "fast", "scenario.mode", ("lockstep",)),
        ("scenario.seed", 1.5, "scenario.seed", ("integer",)),
        ("scenario.name", "a/b", "scenario.name", ("/",)),
        ("scenario.command_delay_ticks", 11, "scenario.command_delay_ticks", ("<= 10",)),
        ("scenario.command_delay_ticks", 0.5, "scenario.command_delay_ticks", ("integer",)),
        ("vehicle.base_link", 12, "vehicle.base_link", ("<= 9",)),
        ("vehicle.model", "eelume_2030", "vehicle.model", ("eelume_2020",)),
        ("rates.mocap_hz", 30.0, "rates.mocap_hz", ("divide",)),
        ("rates.truth_hz", 200.0, "rates.truth_hz", ("divide",)),
        ("mocap.rate_hz", 50.0, "mocap.rate_hz", ("disagrees",)),
        ("mocap.jitter_s", 0.5, "mocap.jitter_s", ("frame period",)),
        ("controller.law", "lqr", "controller.law", ("gsta",)),
        ("scenario.duration_s", math.nan, "scenario.duration_s", ("finite",)),
        ("reference.x_m", [0.0, math.inf], "reference.x_m[1]", ("finite",)),
    ],
)
def test_impossible_values_are_refused_naming_the_key(dotted, value, key, words):
    raw = sc.apply_overrides(_raw(), {dotted: value})
    _refused(raw, key, *words)


def test_command_delay_is_for_lockstep_only():
    raw = sc.apply_overrides(_raw(), {"scenario.mode": "realtime", "scenario.command_delay_ticks": 1})
    _refused(raw, "scenario.command_delay_ticks", "lockstep only", "realtime")
    ok = sc.validate(sc.apply_overrides(_raw(), {"scenario.command_delay_ticks": 1}))
    assert ok.scenario.command_delay_ticks == 1


def test_unknown_section_and_non_table_section():
    raw = _raw()
    raw["plnat"] = {"profile": "ideal"}
    _refused(raw, "plnat", "did you mean '[plant]'")
    raw = _raw()
    raw["rates"] = 100
    _refused(raw, "rates", "expected a table")


def test_faults_are_checked():
    raw = _raw()
    raw["faults"] = {
        "events": [{"kind": "kill", "at_s": 5.0, "node": "controller"}, {"kind": "explode", "at_s": 1.0}]
    }
    _refused(raw, "faults.events[1].kind", "kill")
    raw["faults"]["events"][1] = {"kind": "kill", "at_s": 100.0, "node": "controller"}
    _refused(raw, "faults.events[1].at_s", "before the end")
    raw["faults"]["events"][1] = {"kind": "pause", "at_s": 1.0, "node": "plant_emulator"}
    _refused(raw, "faults.events[1].duration_s", "pause")
    raw["faults"]["events"][1] = {"kind": "kill", "at_s": 1.0, "node": "plantt"}
    _refused(raw, "faults.events[1].node", "plant_emulator")
    raw["faults"]["events"][1] = {"kind": "thruster_failure", "at_s": 1.0}
    _refused(raw, "faults.events[1].index", "index")
    raw["faults"]["events"][1] = {"kind": "thruster_failure", "at_s": 1.0, "index": 3}
    s = sc.validate(raw)
    assert [f.kind for f in s.faults.events] == ["kill", "thruster_failure"]
    assert s.resolved()["faults"]["events"][1]["index"] == 3


def test_overrides_and_resolved_scenario(tmp_path):
    s = sc.load(
        sc.DEFAULT_SCENARIO,
        {"controller.law": "pid", "scenario.duration_s": 3.0, "scenario.seed": 7, "plant.profile": "lab"},
    )
    r = s.resolved()
    assert (
        r["controller"]["law"] == "pid" and r["scenario"]["duration_s"] == 3.0 and r["scenario"]["seed"] == 7
    )
    assert r["plant"]["profile"] == "lab"
    assert r["mocap"]["rate_hz"] == 100.0  # filled from [rates]
    assert r["scenario"]["stall_timeout_s"] == 5.0  # own sections carry their defaults
    assert list(r) == [k for k in sc.SECTION_ORDER if k in r]
    path = s.write(tmp_path)
    assert json.loads(path.read_text()) == r
    full = json.loads((tmp_path / "scenario.full.json").read_text())
    assert full["mocap"]["latency_s"] == 0.0  # the ideal mocap profile, fully expanded
    with pytest.raises(ConfigError, match="section.key"):
        sc.apply_overrides({}, {"duration": 1})


def test_find_names_the_missing_scenario():
    with pytest.raises(ConfigError, match="no scenario 'nope'.*inspection_2020_short"):
        sc.find("nope")


def test_list_scenarios_has_a_line_each():
    rows = sc.list_scenarios()
    assert [r[0] for r in rows] == [f.stem for f in FILES]
    assert all(r[1] != "INVALID" and r[2] for r in rows)


def test_preset_must_belong_to_the_law_and_law_override_picks_one():
    raw = sc.apply_overrides(_raw(), {"controller.preset": "table_6_4"})  # a PID preset
    _refused(raw, "controller.preset", "pid preset, not gsta_adaptive", "table_6_1")
    raw = sc.apply_overrides(_raw(), {"controller.preset": "table_6_9"})
    _refused(raw, "controller.preset", "did you mean", "table_6_4")  # the closest names are offered
    assert sc.load(None, {"controller.law": "pid"}).raw["controller"]["preset"] == "table_6_4"
    assert sc.load(None, {"controller.law": "sta_adaptive"}).raw["controller"]["preset"] == "table_6_2"
    assert (
        sc.load("c_shape_2016", {"controller.law": "pid"}).raw["controller"]["preset"] == "table_5_1_c_shape"
    )
    assert sc.preset_for("gsta", "eelume_2016", "table_4_1_i_shape") == "table_4_1_i_shape"
