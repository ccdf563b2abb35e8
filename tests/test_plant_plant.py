"""plant_emulator.plant: the Plant API (inputs, clipping, state, link states, joint modes, actuators)."""

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

import vehicle
from plant_emulator import Plant, PlantConfig

DEG = math.pi / 180


def test_state_and_link_states_agree_with_vehicle():
    desc = vehicle.eelume_2020()
    plant = Plant(desc)
    q = np.linspace(-0.4, 0.4, 8)
    plant.reset(position=(1, 2, -3), quaternion=(0, 0, math.sin(0.2), math.cos(0.2)), q=q)
    s = plant.state
    assert s.t == 0.0 and np.allclose(s.position, (1, 2, -3)) and np.allclose(s.q, q)
    assert s.thrust.shape == (12,) and s.joint_torque.shape == (8,) and s.zeta.shape == (14,)
    links = plant.link_states()
    model = vehicle.build(desc)
    p, R = vehicle.link_poses(model, vehicle.Data(model), s.x)
    assert np.allclose(links.position, p, atol=1e-12) and np.allclose(links.rotation, R, atol=1e-12)
    assert links.velocity.shape == (9, 3) and np.abs(links.omega).max() == 0.0


@pytest.mark.parametrize("make", [vehicle.eelume_2020, vehicle.eelume_2016], ids=["2020-base5", "2016-base1"])
def test_link_poses_equal_link_states_and_a_reference_conversion(make):
    """link_poses() (forward kinematics + per-frame quaternion) against link_states() and scipy's matrix →
    quaternion in 20 random configurations: positions and [x, y, z, w] to 1e-12, unit, w >= 0. The set holds
    rotations whose direct conversion has w < 0, so the sign convention is exercised."""
    plant = Plant(make())
    rng = np.random.default_rng(11)
    negative_w = 0
    for _ in range(20):
        quat = rng.normal(size=4)
        plant.reset(position=rng.uniform(-3, 3, 3), quaternion=quat / np.linalg.norm(quat),
                    q=rng.uniform(-1.2, 1.2, 8), zeta=rng.normal(size=14))  # fmt: skip
        positions, quats = plant.link_poses()
        links = plant.link_states()
        ref = Rotation.from_matrix(links.rotation).as_quat()  # [x, y, z, w], either sign
        ref *= np.where(ref[:, 3:] < 0.0, -1.0, 1.0)
        negative_w += sum(pin.Quaternion(r).coeffs()[3] < 0 for r in links.rotation)
        assert positions.shape == (9, 3) and quats.shape == (9, 4)
        assert np.allclose(positions, links.position, rtol=0, atol=1e-12)
        assert np.allclose(quats, ref, rtol=0, atol=1e-12)
        assert np.all(quats[:, 3] >= 0.0) and np.allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-14)
        assert np.allclose(Rotation.from_quat(quats).as_matrix(), links.rotation, rtol=0, atol=1e-12)
    assert negative_w > 0


def test_link_velocities_are_world_frame():
    plant = Plant(vehicle.eelume_2020(), PlantConfig(added_mass=False, drag=False, restoring=False))
    zeta = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.5, np.zeros(8)]  # yaw rate about the base centre
    plant.reset(quaternion=(0, 0, math.sin(0.5), math.cos(0.5)), zeta=zeta)
    links = plant.link_states()
    r = links.position - links.position[4]
    assert np.allclose(links.omega, [0, 0, 0.5], atol=1e-12)
    assert np.allclose(links.velocity, np.cross([0, 0, 0.5], r), atol=1e-12)


def test_bad_inputs_are_named_and_commands_are_clipped_and_counted():
    plant = Plant(vehicle.eelume_2020())
    with pytest.raises(ValueError, match="thruster_commands"):
        plant.step(np.full(12, np.nan), np.zeros(8), 0.01)
    with pytest.raises(ValueError, match="joint_inputs"):
        plant.step(np.zeros(12), np.zeros(7), 0.01)
    with pytest.raises(ValueError, match="dt"):
        plant.step(np.zeros(12), np.zeros(8), -0.01)
    with pytest.raises(ValueError, match="q: expected shape"):
        plant.reset(q=np.zeros(3))
    u = np.zeros(12)
    u[0], u[5] = 250.0, -101.0
    plant.step(u, np.zeros(8), 0.01)
    assert plant.saturation_count == 2
    assert plant.state.thrust[0] == pytest.approx(60.0) and plant.state.thrust[5] == pytest.approx(-60.0)


def test_a_step_is_cut_into_integrator_steps():
    """One 50 ms step with step_s = 10 ms equals five 10 ms steps (same zero-order-held inputs)."""
    a, b = Plant(vehicle.eelume_2020()), Plant(vehicle.eelume_2020())
    u, tau = np.full(12, 40.0), np.full(8, 2.0)
    a.step(u, tau, 0.05)
    for _ in range(5):
        b.step(u, tau, 0.01)
    assert a.state.t == pytest.approx(0.05)
    assert np.allclose(a.state.x, b.state.x, atol=1e-14) and np.allclose(
        a.state.zeta, b.state.zeta, atol=1e-13
    )


def test_thrust_pushes_the_robot_the_right_way():
    """Ideal profile, straight robot: equal forward commands on the surge thrusters give +x acceleration
    F/(m + α m_f) at the start."""
    desc = vehicle.eelume_2020(base_link=5)
    plant = Plant(desc, PlantConfig(drag=False, restoring=False))
    u = np.zeros(12)
    surge = [0, 1, 4, 5, 8, 9]  # the (X,±Z) thrusters: their z parts cancel pairwise
    u[surge] = 50.0
    plant.step(u, np.zeros(8), 0.001)
    force = 6 * 0.5 * 60.0 / math.sqrt(2)
    mf = sum(1000 * math.pi * lk.radius_m**2 * lk.length_m for lk in desc.links)
    a_expected = force / (desc.total_mass_kg + 0.2 * mf)
    assert plant.state.v[0] == pytest.approx(a_expected * 0.001, rel=1e-6)


def test_2020_joint_torque_is_limited():
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("lab"))
    plant.step(np.zeros(12), np.full(8, 100.0), 0.01)
    plant.step(np.zeros(12), np.full(8, 100.0), 0.01)
    plant.step(np.zeros(12), np.full(8, 100.0), 0.01)  # after the 20 ms lab delay
    assert np.allclose(plant.state.joint_torque, 16.0)


def test_2016_joints_follow_their_references():
    """The internal P controller (Section 2.3.1) drives the joints to a C-shape reference."""
    plant = Plant(vehicle.eelume_2016(), PlantConfig.profile("ideal"))
    ref = np.array([45, 0, 45, 0, 45, 0, 45, 0]) * DEG
    for _ in range(100):
        plant.step(np.zeros(7), ref, 0.1)
    assert np.abs(plant.state.q - ref).max() < 2.5 * DEG  # a P controller: offset = load / kp
    assert np.abs(plant.state.joint_torque).max() <= 16.0
