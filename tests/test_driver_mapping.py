"""thruster_driver.mapping: the thesis's linear force → command map (2.4.2) and the torque clamp."""

import numpy as np
import pytest

from plant_emulator.actuators import ThrusterParams, thrust_map
from thruster_driver.mapping import clamp_torque, command_to_force, force_to_command


def test_linear_map_and_its_limits():
    f = np.array([-120.0, -60.0, -30.0, 0.0, 6.0, 60.0, 61.0])
    np.testing.assert_allclose(force_to_command(f), [-100, -100, -50, 0, 10, 100, 100])
    np.testing.assert_allclose(force_to_command([25.0], f_max=50.0), [50.0])  # 2016: ≈ 50 N
    np.testing.assert_allclose(force_to_command([30.0, 30.0], f_max=[60.0, 30.0]), [50.0, 100.0])


def test_inverse_inside_the_range():
    rng = np.random.default_rng(0)
    f = rng.uniform(-60, 60, 100)
    np.testing.assert_allclose(command_to_force(force_to_command(f)), f, rtol=1e-12)


def test_driver_map_agrees_with_the_ideal_plant_only():
    """Driver ∘ ideal plant is the identity below saturation; the lab plant's true map is not (thesis 2.4.2:
    "we were not necessarily obtaining the forces we were asking for")."""
    f = np.linspace(-59.0, 59.0, 25)
    np.testing.assert_allclose(thrust_map(force_to_command(f), ThrusterParams.ideal()), f, atol=1e-12)
    err = thrust_map(force_to_command(f), ThrusterParams.lab()) - f
    assert np.max(np.abs(err)) > 5.0


def test_torque_clamp():
    np.testing.assert_allclose(clamp_torque([-20.0, -3.0, 0.0, 15.9, 16.1]), [-16, -3, 0, 15.9, 16])
    np.testing.assert_allclose(clamp_torque([5.0], limit=2.0), [2.0])


@pytest.mark.parametrize(
    "call, word",
    [
        (lambda: force_to_command([np.nan]), "desired thrust"),
        (lambda: force_to_command([1.0], f_max=0.0), "f_max"),
        (lambda: clamp_torque([np.inf]), "desired joint torque"),
        (lambda: clamp_torque([1.0], limit=-1.0), "torque limit"),
    ],
)
def test_bad_input_raises(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_list_maps_equal_the_numpy_maps_bit_for_bit():
    from thruster_driver.mapping import clamped, commands

    rng = np.random.default_rng(4)
    f = np.concatenate([rng.normal(0, 80, 500), [0.0, -0.0, 60.0, -60.0, 1e-300, -1e300]])
    f_max = rng.uniform(20, 70, f.size)
    got, ref = commands(f.tolist(), f_max.tolist()), force_to_command(f, f_max).tolist()
    assert got == ref and [np.copysign(1, v) for v in got] == [np.copysign(1, v) for v in ref]
    assert min(got) == -100.0 and max(got) == 100.0
    tau = np.concatenate([rng.normal(0, 20, 500), [0.0, -0.0, 16.0, -16.0]])
    got, ref = clamped(tau.tolist(), 16.0), clamp_torque(tau, 16.0).tolist()
    assert got == ref and [np.copysign(1, v) for v in got] == [np.copysign(1, v) for v in ref]
