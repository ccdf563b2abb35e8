"""The plant's physics checked against physics: conservation laws, hovering, the roll pendulum."""

import math

import numpy as np
import pytest

import vehicle
from plant_emulator import Plant, PlantConfig

DEG = math.pi / 180
C_SHAPE = np.array([45, 0, 45, 0, 45, 0, 45, 0]) * DEG


def _momenta(desc, links):
    """Total linear momentum and angular momentum about the system's centre of mass, from link_states() and
    the description's masses and cylinder inertias alone."""
    m = np.array([lk.mass_kg for lk in desc.links])
    r = np.array([lk.radius_m for lk in desc.links])
    L = np.array([lk.length_m for lk in desc.links])
    inertia = np.zeros((9, 3, 3))
    inertia[:, 0, 0] = m * r**2 / 2
    inertia[:, 1, 1] = inertia[:, 2, 2] = m * (3 * r**2 + L**2) / 12
    P = (m[:, None] * links.velocity).sum(0)
    com = (m[:, None] * links.position).sum(0) / m.sum()
    v_com = P / m.sum()
    spin = np.einsum("nij,njk,nlk,nl->i", links.rotation, inertia, links.rotation, links.omega)
    orbit = (m[:, None] * np.cross(links.position - com, links.velocity - v_com)).sum(0)
    return P, spin + orbit


def test_momentum_is_conserved_without_water():
    """Added mass, drag, restoring off; random initial velocities and random joint torques for 5 s, RK4 at
    1 ms: linear and angular momentum (about the centre of mass) stay within 1e-6 of their magnitudes."""
    rng = np.random.default_rng(20)
    desc = vehicle.eelume_2020()
    cfg = PlantConfig(added_mass=False, drag=False, restoring=False, step_s=0.001)
    plant = Plant(desc, cfg)
    plant.reset(q=rng.uniform(-0.5, 0.5, 8), zeta=rng.normal(0, 0.3, 14))
    P0, H0 = _momenta(desc, plant.link_states())
    assert np.linalg.norm(P0) > 1 and np.linalg.norm(H0) > 1
    worst_p = worst_h = 0.0
    zero = np.zeros(desc.n_thrusters)
    for _ in range(100):  # 100 × 50 ms: torques change every 50 ms
        plant.step(zero, rng.uniform(-16, 16, 8), 0.05)
        P, H = _momenta(desc, plant.link_states())
        worst_p = max(worst_p, np.linalg.norm(P - P0) / np.linalg.norm(P0))
        worst_h = max(worst_h, np.linalg.norm(H - H0) / np.linalg.norm(H0))
    assert plant.t == pytest.approx(5.0)
    assert np.abs(plant.state.qdot).max() > 0.1  # the joints really moved
    assert worst_p < 1e-6 and worst_h < 1e-6, (worst_p, worst_h)


def _energy_run(cfg, seconds, rng):
    plant = Plant(vehicle.eelume_2020(), cfg)
    plant.reset(q=rng.uniform(-0.5, 0.5, 8), zeta=rng.normal(0, 0.3, 14))
    energies = [plant.kinetic_energy()]
    for _ in range(int(round(seconds / 0.05))):
        plant.step(np.zeros(12), np.zeros(8), 0.05)
        energies.append(plant.kinetic_energy())
    return np.array(energies)


def test_kinetic_energy_is_conserved_with_added_mass():
    """Only added mass on, no input, RK4 at 1 ms: ½ζᵀM(q)ζ conserved to 1e-4 relative over 10 s."""
    cfg = PlantConfig(added_mass=True, drag=False, restoring=False, step_s=0.001)
    e = _energy_run(cfg, 10.0, np.random.default_rng(21))
    assert e[0] > 1.0
    assert np.abs(e / e[0] - 1).max() < 1e-4


def test_kinetic_energy_never_increases_with_drag():
    cfg = PlantConfig(added_mass=True, drag=True, restoring=False, step_s=0.001)
    e = _energy_run(cfg, 5.0, np.random.default_rng(22))
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.5 * e[0]  # and drag really dissipates


@pytest.mark.parametrize("q", [np.zeros(8), C_SHAPE], ids=["I-shape", "C-shape"])
def test_ideal_robot_hovers(q):
    """Ideal profile, zero input: drift below 1 mm in 60 s (neutral buoyancy, CG at CB, no thrust)."""
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("ideal"))
    plant.reset(position=(1.0, 2.0, -1.5), q=q)
    p0, _ = plant.link_states().position, None
    for _ in range(60):
        plant.step(np.zeros(12), np.zeros(8), 1.0)
    drift = np.linalg.norm(plant.link_states().position - p0, axis=1).max()
    assert plant.t == pytest.approx(60.0)
    assert drift < 1e-3


def test_lab_roll_pendulum_period():
    """Lab profile (CG 1 cm below CB): a small roll of the straight robot oscillates with the analytic
    pendulum period T = 2π √(I_roll / (W z_g)), I_roll = Σ (m r²/2 + m z_g²), within 5 %."""
    desc = vehicle.eelume_2020()
    cfg = PlantConfig.profile("lab")
    z_g = cfg.cg_offset_m
    assert z_g > 0
    plant = Plant(desc, cfg)
    phi0 = 3 * DEG
    plant.reset(quaternion=(math.sin(phi0 / 2), 0, 0, math.cos(phi0 / 2)))
    t, roll = [], []
    for _ in range(800):
        plant.step(np.zeros(12), np.zeros(8), 0.01)
        R = plant.link_states().rotation[4]
        t.append(plant.t)
        roll.append(math.atan2(R[2, 1], R[2, 2]))
    t, roll = np.array(t), np.array(roll)
    up = np.where((roll[:-1] < 0) & (roll[1:] >= 0))[0]
    crossings = t[up] - roll[up] * (t[up + 1] - t[up]) / (roll[up + 1] - roll[up])
    assert len(crossings) >= 4
    period = np.diff(crossings).mean()
    inertia = sum(lk.mass_kg * (lk.radius_m**2 / 2 + z_g**2) for lk in desc.links)
    analytic = 2 * math.pi * math.sqrt(inertia / (desc.total_mass_kg * cfg.g_m_s2 * z_g))
    assert period == pytest.approx(analytic, rel=0.05)
    assert np.abs(roll).max() < 1.05 * phi0  # small oscillation, damped, not growing
