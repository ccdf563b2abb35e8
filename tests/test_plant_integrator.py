"""plant_emulator.integrator: order of accuracy, and the plant's accuracy contract."""

import math

import numpy as np
import pinocchio as pin
import pytest

import vehicle
from plant_emulator import Plant, PlantConfig
from plant_emulator.integrator import INTEGRATORS, dexpinv_free_flyer, substeps

DEG = math.pi / 180


def _manoeuvre(desc, step_s, seconds=10.0, seed=30):
    """10 s under scripted inputs (lab profile, full hydrodynamics): thruster commands and joint inputs
    piecewise constant, changing every 2 s. Returns the link poses at the end."""
    rng = np.random.default_rng(seed)
    plant = Plant(desc, PlantConfig.profile("lab", step_s=step_s))
    q0 = np.array([30, 0, 30, 0, 30, 0, 30, 0]) * DEG
    plant.reset(position=(0, 0, -2), q=q0)
    for _ in range(int(seconds / 2)):
        u = rng.uniform(-70, 70, desc.n_thrusters)
        joints = rng.uniform(-6, 6, 8) if desc.joint_mode == "torque" else q0 + rng.uniform(-0.3, 0.3, 8)
        for _ in range(200):  # the rig's 10 ms tick
            plant.step(u, joints, 0.01)
    links = plant.link_states()
    return links.position, links.rotation


def _errors(a, b):
    dp = np.linalg.norm(a[0] - b[0], axis=1).max()
    da = max(np.linalg.norm(pin.log3(a[1][i].T @ b[1][i])) for i in range(9))
    return dp, da


@pytest.mark.parametrize("make", [vehicle.eelume_2020, vehicle.eelume_2016], ids=["2020", "2016"])
def test_default_step_meets_the_accuracy_contract(make):
    """After a 10 s manoeuvre the default step agrees with a 10× smaller step within 1 mm and 0.1°."""
    desc = make()
    default = PlantConfig().step_s
    assert 0.01 / default == round(0.01 / default)  # divides the rig's 10 ms tick
    coarse, fine = _manoeuvre(desc, default), _manoeuvre(desc, default / 10)
    start = np.zeros(3)
    travelled = np.linalg.norm(fine[0][4] - start - np.array([0, 0, -2]))
    dp, da = _errors(coarse, fine)
    assert travelled > 0.2  # a real manoeuvre, not a robot at rest
    assert dp < 1e-3 and da < 0.1 * DEG, (dp, da / DEG)


def test_rk4_is_fourth_order_on_the_group():
    """A free body (rigid, added mass, no drag) tumbling in 3D: halving the step divides the error by ~16."""
    desc = vehicle.eelume_2020()
    cfg = PlantConfig(drag=False, restoring=False)
    ends = {}
    for h in (0.02, 0.01, 0.00125):
        plant = Plant(desc, PlantConfig(**{**cfg.__dict__, "step_s": h}))
        zeta = np.r_[0.2, -0.1, 0.3, 0.8, -0.6, 0.9, np.linspace(-0.5, 0.5, 8)]
        plant.reset(q=np.full(8, 0.3), zeta=zeta)
        plant.step(np.zeros(12), np.zeros(8), 2.0)
        ends[h] = (plant.link_states().position, plant.link_states().rotation)
    e1 = _errors(ends[0.02], ends[0.00125])
    e2 = _errors(ends[0.01], ends[0.00125])
    assert e1[0] / e2[0] > 12 and e1[1] / e2[1] > 12, (e1, e2)


def test_dexpinv_matches_the_series():
    """dexp⁻¹(θ, ξ) ≈ ξ + ½ad_θ ξ + ad_θ² ξ / 12 with Pinocchio's se(3) bracket (ad_θ ξ = θ ×ξ)."""
    rng = np.random.default_rng(31)
    theta, xi = rng.normal(size=14), rng.normal(size=14)
    ad = pin.Motion(theta[:6]).action  # 6×6 matrix of θ× on [v; ω]
    expected = xi.copy()
    expected[:6] = xi[:6] + 0.5 * ad @ xi[:6] + ad @ ad @ xi[:6] / 12
    assert np.allclose(dexpinv_free_flyer(theta, xi), expected, atol=1e-12)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_integrators_on_a_harmonic_oscillator(name):
    """Euclidean sanity check of each scheme's order on ẍ = −x over one period."""
    order = {"euler": 1, "rk2": 2, "rk4": 4}[name]
    step = INTEGRATORS[name]

    def run(h):
        x, v = np.zeros(14), np.zeros(14)
        x[0] = 1.0
        for k in range(int(round(2 * math.pi / h))):
            x, v = step(lambda t, x, v: -x, lambda x, dx: x + dx, k * h, x, v, h)
        return abs(x[0] - math.cos(2 * math.pi))

    ratio = run(2 * math.pi / 200) / run(2 * math.pi / 400)
    assert ratio > 0.8 * 2**order, ratio


def test_substeps():
    assert substeps(0.01, 0.01) == (1, 0.01)
    assert substeps(0.01, 0.004) == (3, pytest.approx(0.01 / 3))
    assert substeps(0.05, 0.001)[0] == 50


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_a_given_start_acceleration_is_the_same_step(name):
    """Passing a0 = acc(t, x, v) gives exactly the step that evaluates it itself, and acc is then called
    one time fewer (the plant's prepared first stage relies on both)."""
    calls = []

    def acc(t, x, v):
        calls.append(t)
        return -x - 0.3 * v * np.abs(v)

    rng = np.random.default_rng(3)
    x, v = rng.normal(size=14), rng.normal(size=14)
    step = INTEGRATORS[name]
    x1, v1 = step(acc, lambda x, dx: x + dx, 0.5, x, v, 0.01)
    n_own = len(calls)
    x2, v2 = step(acc, lambda x, dx: x + dx, 0.5, x, v, 0.01, a0=acc(0.5, x, v))
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)
    assert len(calls) == 2 * n_own and calls[0] == 0.5
