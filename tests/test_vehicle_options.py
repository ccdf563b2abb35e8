"""The [vehicle] options joint_mode and max_thrust_n (Section 7.4: the 2016 joints driven by torque, thrusters
limited at 100 N): vehicle.description.with_options / from_section, the scenario's validation, and what the
plant, controller and driver build from a resolved scenario."""

from __future__ import annotations

import pytest

import vehicle
from bus.config import ConfigError
from ops import scenario
from vehicle.description import from_section, with_options


def test_options_change_only_what_they_name():
    d = vehicle.eelume_2016(5)
    assert d.joint_mode == "position" and d.max_thrust_n == 50.0
    t = with_options(d, "torque", 100.0)
    assert t.joint_mode == "torque" and {th.max_thrust_n for th in t.thrusters} == {100.0}
    assert (t.links, t.base_link, t.joint_torque_limit_nm) == (d.links, d.base_link, d.joint_torque_limit_nm)
    assert [(th.link, th.direction) for th in t.thrusters] == [(th.link, th.direction) for th in d.thrusters]
    assert with_options(d) == d
    with pytest.raises(ValueError, match="joint_mode"):
        with_options(d, "servo")
    with pytest.raises(ValueError, match="max_thrust_n"):
        with_options(d, max_thrust_n=float("nan"))


def test_from_section_gives_the_plant_and_the_controller_their_models_with_the_options():
    sec = {
        "model": "eelume_2016",
        "base_link": 5,
        "plant_model": "eelume_2016_short",
        "joint_mode": "torque",
        "max_thrust_n": 100.0,
    }
    ctrl, plant = from_section(sec), from_section(sec, plant=True)
    assert (ctrl.name, plant.name) == ("eelume_2016", "eelume_2016_short")
    for d in (ctrl, plant):
        assert d.joint_mode == "torque" and d.max_thrust_n == 100.0 and d.base_link == 5
    assert from_section({}) == vehicle.eelume_2020()


@pytest.mark.parametrize("name", ["task_priority_2016", "task_priority_2016_short_links"])
def test_the_2016_task_priority_cases_run_section_7_4s_robot(name):
    """Section 7.4: torque-driven joints and 100 N thrusters; every node builds that robot from the file."""
    veh = scenario.load(name).resolved()["vehicle"]
    assert veh["joint_mode"] == "torque" and veh["max_thrust_n"] == 100.0
    for plant in (False, True):
        d = from_section(veh, plant=plant)
        assert d.joint_mode == "torque" and d.max_thrust_n == 100.0
    default = scenario.load("c_shape_2016").resolved()["vehicle"]  # the Chapter 3-5 robot keeps its servo
    assert from_section(default).joint_mode == "position" and from_section(default).max_thrust_n == 50.0


def test_bad_options_are_refused_by_name():
    with pytest.raises(ConfigError, match="vehicle.joint_mode"):
        scenario.load("task_priority_2016", {"vehicle.joint_mode": "servo"}).resolved()
    with pytest.raises(ConfigError, match="vehicle.max_thrust_n"):
        scenario.load("task_priority_2016", {"vehicle.max_thrust_n": -5.0}).resolved()


def test_rig_run_applies_the_laws_joint_torques_and_the_100_n_limit(tmp_path):
    """`ops run task_priority_2016` (lockstep, 3 s, a set-point step at 0.5 s): the plant applies over step k
    the joint torques the controller asked for at tick k (torque mode: not a servo's), and thrusts beyond the
    2016 model's own 50 N (the 100 N of Section 7.4) reach the plant."""
    import subprocess
    import sys

    import numpy as np

    from ops import analysis as an

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "ops",
            "run",
            "task_priority_2016",
            "--duration",
            "3",
            "--controller",
            "smc",
            "--set",
            "reference.times_s=[0.0, 0.5, 50.0, 90.0]",
            "--out",
            str(tmp_path / "runs"),
            "--quiet",
            "--no-report",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    log = an.read_mcap(an.find_mcap(next((tmp_path / "runs").iterdir())))
    truth = {m["tick"]: m for m in log.get("plant/truth")}
    desired = {m["tick"]: m for m in log.get("controller/desired")}
    ticks = [k for k in sorted(desired) if k + 1 in truth]
    assert len(ticks) > 250
    applied = np.array([truth[k + 1]["joint_torque"] for k in ticks])
    asked = np.array([desired[k]["joint_torque"] for k in ticks])
    assert np.abs(asked).max() > 1.0
    np.testing.assert_allclose(applied, asked, atol=1e-9)
    thrust = np.abs([truth[k]["thrust"] for k in truth])
    assert 50.0 < thrust.max() <= 100.0 + 1e-9
