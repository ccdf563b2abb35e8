"""The faster plant and controller compute what 8d7a9c5's did (issue 14), checked against a second path.

tests/reference_dynamics.py keeps 8d7a9c5's right-hand side (kinematics by transforming Pinocchio's
world Jacobian, the per-link wrenches, the drag strips) and its RKMK4 step. The current code reaches the same
numbers by other arithmetic (Pinocchio's frame Jacobians, fused matrix products, Cholesky tests instead of
eigen-decompositions), so the results agree to round-off, not bit for bit; the tolerances here are the ones
docs/performance.md states:
- one right-hand-side evaluation: M and h within 1e-12 of their largest entry;
- 300 plant steps (3 s, RKMK4 at 10 ms, C-shape moving under thrust): every state entry within 1e-9;
- the controller's per-tick products against the vehicle functions they replace (B(q), the end Jacobians
  and poses) within 1e-12.
"""

import math

import numpy as np
import pytest
import reference_dynamics as ref

import vehicle
from plant_emulator import Plant, PlantConfig
from vehicle.dynamics import terms_pin
from vehicle.model import x_to_pin


def _random_state(rng, model):
    quat = rng.normal(size=4)
    x = vehicle.configuration(rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(-1.2, 1.2, 8))
    return x_to_pin(model, x), rng.normal(size=14)


@pytest.mark.parametrize("base_link", [1, 5])
@pytest.mark.parametrize(
    "hydro",
    [
        vehicle.Hydro(),
        vehicle.Hydro(buoyancy_factor=0.995, cg_offset_m=0.01),
        vehicle.Hydro(drag=False, added_mass=False),
    ],
)
def test_right_hand_side_matches_the_reference(base_link, hydro):
    model = vehicle.build(vehicle.eelume_2020(base_link=base_link), hydro)
    data, pd = vehicle.Data(model), model.pin.createData()
    rng = np.random.default_rng(14)
    for _ in range(20):
        xp, vp = _random_state(rng, model)
        thrust = rng.normal(size=model.n_thrusters) * 20.0
        for current in (None, rng.normal(size=3) * 0.2):
            M, h = terms_pin(model, data, xp, vp, current, thrust=thrust)
            M_ref, h_ref = ref.terms(model, pd, xp, vp, current, thrust)
            assert np.abs(M - M_ref).max() <= 1e-12 * np.abs(M_ref).max()
            assert np.abs(h - h_ref).max() <= 1e-12 * np.abs(h_ref).max()
            assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())


def test_kinematics_match_the_reference():
    model = vehicle.build(vehicle.eelume_2020())
    data, pd = vehicle.Data(model), model.pin.createData()
    rng = np.random.default_rng(7)
    xp, vp = _random_state(rng, model)
    a = vehicle.kinematics.update(model, data, xp, vp)
    R, p, J, nu, a_ref = ref.kinematics(model, pd, xp, vp)
    for got, want in ((data.R, R), (data.p, p), (data.J, J), (data.nu, nu), (a, a_ref)):
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


@pytest.mark.parametrize("profile", ["ideal"])
def test_plant_trajectory_matches_the_reference_rkmk4(profile):
    """300 steps of Plant.step against 8d7a9c5's RKMK4 with its right-hand side, the same inputs (ideal
    thrusters and joints: the thrust and joint torque are exactly the command's over each step)."""
    desc = vehicle.eelume_2020()
    plant = Plant(desc, PlantConfig.profile(profile))
    q = np.radians([55.0, 0, 55.0, 0, 55.0, 0, 55.0, 0])
    zeta = np.r_[0.2, 0.1, -0.1, 0.05, 0.1, -0.1, np.full(8, 0.1)]
    plant.reset(position=(0.0, 0.0, -1.0), q=q, zeta=zeta)
    model, pd = plant.model, plant.model.pin.createData()
    xp, vp = plant._xp.copy(), plant._vp.copy()
    rng = np.random.default_rng(3)
    worst = 0.0
    for k in range(300):
        if k % 50 == 0:
            u = rng.uniform(-60.0, 60.0, plant.m)
            tq = rng.uniform(-4.0, 4.0, 8)
        plant.step(u, tq, 0.01)
        thrust = u / 100.0 * np.array([th.max_thrust_n for th in desc.thrusters])
        tau = np.zeros(14)
        tau[6:] = np.clip(tq, -desc.joint_torque_limit_nm, desc.joint_torque_limit_nm)[plant._jperm]
        xp, vp = ref.rk4_step(model, pd, xp, vp, tau, thrust, 0.01)
        worst = max(worst, np.abs(plant._xp - xp).max(), np.abs(plant._vp - vp).max())
    assert np.abs(vp).max() > 0.05  # it moved
    assert worst <= 1e-9, worst


def test_controller_kinematics_match_the_vehicle_functions():
    from controller.config import ControllerConfig
    from controller.core import Controller
    from controller.references import Schedule, shape_joints

    q = shape_joints("c_shape", 8, math.radians(55.0))
    config = ControllerConfig.from_mapping(
        {"law": "gsta_adaptive", "preset": "table_7_2", "reference": "srmtp"}
    )
    ctrl = Controller(vehicle.eelume_2020(), config, Schedule.constant([0.0, 0.0, -1.0], np.zeros(3), q))
    rng = np.random.default_rng(5)
    quat = rng.normal(size=4)
    x = vehicle.configuration(rng.normal(size=3), quat / np.linalg.norm(quat), q + rng.normal(0, 0.2, 8))
    ctrl._kinematics(x)
    m, d = ctrl.model, vehicle.Data(ctrl.model)
    (pf, Rf), (pb, Rb), Jf, Jb = ctrl._end_poses()
    (pf_v, Rf_v), (pb_v, Rb_v) = vehicle.end_poses(m, d, x)
    pairs = (
        (ctrl._B, vehicle.thruster_jacobian(m, d, x)),
        (Jf, vehicle.front_end_jacobian(m, d, x)),
        (Jb, vehicle.back_end_jacobian(m, d, x)),
        (pf, pf_v),
        (pb, pb_v),
        (Rf, Rf_v),
        (Rb, Rb_v),
    )
    for got, want in pairs:
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
