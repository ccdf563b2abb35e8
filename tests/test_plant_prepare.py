"""Plant.prepare: the command-free part of a first stage evaluated ahead, with bit-identical results."""

import math

import numpy as np
import pytest

import vehicle
from plant_emulator import Plant, PlantConfig

DEG = math.pi / 180
C_SHAPE = np.array([40, 0, 40, 0, 40, 0, 40, 0]) * DEG

CASES = {
    "2020-ideal": (vehicle.eelume_2020, dict(profile="ideal")),
    "2020-lab": (vehicle.eelume_2020, dict(profile="lab")),
    "2020-current": (vehicle.eelume_2020, dict(profile="ideal", current_m_s=(0.2, -0.1, 0.05))),
    "2020-lab-2-substeps": (vehicle.eelume_2020, dict(profile="lab", step_s=0.005)),
    "2016-ideal": (vehicle.eelume_2016, dict(profile="ideal")),
    "2016-lab-current": (vehicle.eelume_2016, dict(profile="lab", current_m_s=(0.0, 0.15, 0.0))),
}


def _plant(make, kw) -> Plant:
    kw = dict(kw)
    plant = Plant(make(), PlantConfig.profile(kw.pop("profile"), **kw))
    zeta = np.r_[0.2, 0.1, -0.1, 0.05, 0.1, -0.1, np.full(8, 0.1)]
    plant.reset(position=(0, 0, -2), quaternion=(0.1, -0.2, 0.3, 0.9), q=C_SHAPE, zeta=zeta)
    return plant


def _inputs(rng, plant: Plant):
    u = rng.uniform(-110, 110, plant.m)  # some beyond ±100: clipping is on the path too
    if plant.position_joints:
        return u, C_SHAPE + rng.uniform(-0.3, 0.3, 8)
    return u, rng.uniform(-20, 20, 8)  # some beyond the 16 Nm limit


def _same(a, b) -> bool:
    keys = ("position", "quaternion", "q", "v", "omega", "qdot", "thrust", "joint_torque")
    return a.t == b.t and all(np.array_equal(getattr(a, k), getattr(b, k)) for k in keys)


@pytest.mark.parametrize("case", sorted(CASES))
def test_prepare_before_every_step_is_bit_identical(case):
    """Twin plants, 200 steps of 10 ms under the same random commands: one calls prepare() (and reads its
    poses) before every step, the other never does. Every state is exactly equal (np.array_equal)."""
    make, kw = CASES[case]
    a, b = _plant(make, kw), _plant(make, kw)
    rng = np.random.default_rng(7)
    for k in range(200):
        u, joints = _inputs(rng, a)
        a.link_poses()
        a.prepare()
        if k % 50 == 49:
            a.link_states()  # other reads between prepare() and step() change nothing either
        a.step(u, joints, 0.01)
        b.step(u, joints, 0.01)
        assert _same(a.state, b.state), f"{case}: states differ after step {k}"
    moved = np.linalg.norm(a.state.position - (0, 0, -2))
    assert moved > 0.01 and a.saturation_count == b.saturation_count > 0


def test_prepared_terms_are_used_only_at_the_state_they_were_computed_at():
    """The step takes the prepared terms (the very arrays) when the state is unchanged; a reset, a new
    current or a step drops them, and a step after such a change equals one that never prepared."""
    plant = _plant(*CASES["2020-ideal"])
    plant.prepare()
    prepared = plant._prepared
    terms = plant._start_terms()
    assert all(x is y for x, y in zip(terms, (prepared.chol, prepared.h0, prepared.B), strict=True))  # hit
    assert plant._prepared is None and plant._start_terms()[0] is not prepared.chol  # ... once
    u, tau = np.full(12, 30.0), np.full(8, 2.0)
    for change in ("current", "reset", "step"):
        a, b = _plant(*CASES["2020-ideal"]), _plant(*CASES["2020-ideal"])
        a.prepare()
        for p in (a, b):
            if change == "current":
                p.set_current((0.3, 0.0, -0.1))
            elif change == "reset":
                p.reset(position=(1, 0, -3), q=-C_SHAPE)
            else:
                p.step(u, tau, 0.01)
        assert a._prepared is None, change
        a.step(u, tau, 0.01)
        b.step(u, tau, 0.01)
        assert _same(a.state, b.state), change


@pytest.mark.parametrize("profile", ["ideal", "lab"])
def test_first_stage_is_the_forward_dynamics_with_the_thrust_and_joint_torque(profile):
    """With the (first-order) euler integrator a step is v' = v + h v̇(first stage), so the split first stage
    (M, h₀, B prepared; B f and the joint torque added after) must equal vehicle.forward_dynamics with
    τ = B(q) f + [0; τ_q] and the current, f the thrust at the start of the step."""
    cfg = PlantConfig.profile(profile, integrator="euler", current_m_s=(0.1, 0.2, 0.0))
    plant = Plant(vehicle.eelume_2020(), cfg)
    zeta = np.r_[0.3, -0.1, 0.1, 0.1, -0.2, 0.1, np.linspace(-0.3, 0.3, 8)]
    plant.reset(position=(0, 0, -2), q=C_SHAPE, zeta=zeta)
    u, tau_q = np.linspace(-80, 80, 12), np.linspace(-10, 10, 8)
    for _ in range(3):  # the lab thrusters spin up, the lab joints' 20 ms delay passes
        plant.step(u, tau_q, 0.01)
    s0 = plant.state
    plant.prepare()
    plant.step(u, tau_q, 0.01)
    s1 = plant.state
    f = s1.thrust if profile == "ideal" else s0.thrust  # lab: the lag's profile starts at the actual thrust
    model = vehicle.build(plant.description, cfg.hydro())
    data = vehicle.Data(model)
    tau = vehicle.thruster_jacobian(model, data, s0.x) @ f + np.r_[np.zeros(6), s1.joint_torque]
    expected = vehicle.forward_dynamics(model, data, s0.x, s0.zeta, tau, current=cfg.current_m_s)
    got = (s1.zeta - s0.zeta) / 0.01
    assert np.abs(expected).max() > 1.0 and np.abs(f).max() > 10.0
    assert np.allclose(got, expected, rtol=1e-9, atol=1e-9), np.abs(got - expected).max()
