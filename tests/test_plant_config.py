"""plant_emulator.config: profiles, scenario loading by bus.config's rules, actuator resolution."""

import pytest

import vehicle
from bus.config import ConfigError
from plant_emulator import PlantConfig


def test_default_is_the_ideal_profile():
    cfg = PlantConfig()
    assert cfg == PlantConfig.profile("ideal")
    assert cfg.added_mass and cfg.drag and cfg.restoring
    assert cfg.buoyancy_factor == 1.0 and cfg.cg_offset_m == 0.0
    t = cfg.thruster_params(vehicle.eelume_2020())
    assert t.ideal and t.max_thrust_n == 60.0 and t.tau_s == 0.0
    assert cfg.thruster_params(vehicle.eelume_2016()).max_thrust_n == 50.0
    j = cfg.joint_params(vehicle.eelume_2020())
    assert j.torque_limit_nm == 16.0 and j.delay_s == 0.0 and j.dead_zone_nm == 0.0


def test_lab_profile():
    cfg = PlantConfig.profile("lab")
    assert cfg.profile_name == "lab" and cfg.buoyancy_factor < 1.0 and cfg.cg_offset_m > 0.0
    t = cfg.thruster_params(vehicle.eelume_2020())
    assert not t.ideal and t.tau_s > 0 and t.dead_zone_command > 0 and t.reverse_ratio < 1
    j = cfg.joint_params(vehicle.eelume_2020())
    assert j.delay_s > 0 and j.dead_zone_nm > 0
    hydro = cfg.hydro()
    assert hydro.buoyancy_factor == cfg.buoyancy_factor and hydro.cg_offset_m == cfg.cg_offset_m


def test_switches_reach_the_hydro():
    h = PlantConfig(added_mass=False, drag=False, restoring=False).hydro()
    assert (h.added_mass, h.drag, h.restoring) == (False, False, False)
    assert PlantConfig(c_dc=0.7).hydro().c_dc == 0.7


def test_from_mapping_profile_plus_overrides_and_round_trip():
    cfg = PlantConfig.from_mapping(
        {"profile": "lab", "drag": False, "current_m_s": [0.1, 0, 0], "thruster": {"tau_s": 0.2}}
    )
    assert cfg.profile_name == "lab" and not cfg.drag and cfg.current_m_s == (0.1, 0.0, 0.0)
    assert cfg.buoyancy_factor == PlantConfig.profile("lab").buoyancy_factor
    t = cfg.thruster_params(vehicle.eelume_2016())
    assert t.tau_s == 0.2 and t.max_thrust_n == 50.0 and not t.ideal
    assert PlantConfig.from_mapping(cfg.to_mapping()) == cfg
    assert PlantConfig.from_dict({}) == PlantConfig()


@pytest.mark.parametrize(
    "mapping, key",
    [
        ({"dragg": False}, "plant.dragg"),
        ({"profile": "wet"}, "plant.profile"),
        ({"step_s": 0.02}, "plant.step_s"),
        ({"step_s": float("nan")}, "plant.step_s"),
        ({"integrator": "leapfrog"}, "plant.integrator"),
        ({"drag": "yes"}, "plant.drag"),
        ({"thruster": {"tau": 0.1}}, "plant.thruster.tau"),
        ({"thruster": {"tau_s": -1.0}}, "plant.thruster"),
        ({"joint": {"delay_s": -0.01}}, "plant.joint"),
    ],
)
def test_bad_configuration_names_the_key(mapping, key):
    with pytest.raises(ConfigError) as exc:
        PlantConfig.from_mapping(mapping)
    assert exc.value.key == key


def test_profile_rejects_unknown_override():
    with pytest.raises(ConfigError, match="plant.wobble"):
        PlantConfig.profile("lab", wobble=1)
