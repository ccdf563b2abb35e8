"""controller.config: the scenario's [controller] section, strict, with the thesis's SRMTP gains."""

import tomllib
from pathlib import Path

import pytest

from bus.config import ConfigError
from controller.config import ControllerConfig

ROOT = Path(__file__).resolve().parents[1]


def test_every_scenario_file_loads():
    files = sorted((ROOT / "ops" / "scenarios").glob("*.toml"))
    assert files
    for f in files:
        section = tomllib.loads(f.read_text()).get("controller", {})
        cfg = ControllerConfig.from_mapping(section)
        assert cfg.law == section.get("law", cfg.law)


def test_thesis_task_gains_and_overrides():
    assert ControllerConfig(tasks="front_back_pose").lambdas() == ((0.5,) * 6, (0.5,) * 6)  # (2.13)
    l1, l2, l3 = ControllerConfig(tasks="centre_pitch_yaw").lambdas()  # (7.29)
    assert l1 == (0.5, 0.5, 0.5, 0.1, 0.5, 0.5) and l2 == l3 == (0.5, 0.5)
    cfg = ControllerConfig.from_mapping({"law": "gsta_adaptive", "preset": "table_6_1",
                                         "gains": {"k1_0": [10.0] * 14}})  # fmt: skip
    params = cfg.law_params()
    assert params.k1_0 == (10.0,) * 14 and params.alpha_m == 0.05  # the rest of Table 6.1 kept
    assert ControllerConfig.from_mapping({"preset": "table_6_1"}).law_params() == "table_6_1"


@pytest.mark.parametrize(
    "section, key",
    [
        ({"ekf": {"gate_positon": 10.0}}, "controller.ekf.gate_positon"),
        ({"law": "lqr"}, "controller.law"),
        ({"budget_s": float("nan")}, "controller.budget_s"),
        ({"allocation": {"saturation": "magic"}}, "controller.allocation.saturation"),
        ({"task_gains": [[0.5] * 6]}, "controller.task_gains"),
        (
            {"tasks": "centre_pitch_yaw", "task_gains": [[0.5] * 6, [0.5, 0.5], [0.5, -1.0]]},
            "controller.task_gains[2]",
        ),
        ({"ekf": {"joint_std_rad": -1.0}}, "controller.ekf"),
    ],
)
def test_bad_values_name_the_key(section, key):
    with pytest.raises(ConfigError) as exc:
        ControllerConfig.from_mapping(section)
    assert exc.value.key == key


def test_unknown_gain_names_the_key():
    cfg = ControllerConfig.from_mapping({"law": "pid", "preset": "table_6_4", "gains": {"kpp": 1.0}})
    with pytest.raises(ConfigError) as exc:
        cfg.law_params()
    assert exc.value.key == "controller.gains.kpp"
