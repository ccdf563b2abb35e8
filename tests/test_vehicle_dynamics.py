"""vehicle.dynamics + vehicle.hydro: M(q), h(q, ζ) of (2.1) checked against Pinocchio and against physics."""

import math

import numpy as np
import pinocchio as pin
import pytest

import vehicle

OFF = vehicle.Hydro(added_mass=False, drag=False, restoring=False)


def _random_x(rng):
    quat = rng.normal(size=4)
    return vehicle.configuration(rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(-1, 1, 8))


@pytest.mark.parametrize("base", [1, 5])
def test_rigid_terms_equal_pinocchio(base):
    """The batched per-link sums give exactly crba, nonLinearEffects (gravity off) and aba."""
    rng = np.random.default_rng(10)
    model = vehicle.build(vehicle.eelume_2020(base_link=base), OFF)
    data, pd = vehicle.Data(model), model.pin.createData()
    x, zeta, tau = _random_x(rng), rng.normal(size=14), rng.normal(size=14)
    xp, vp, tp = x[model.x_perm], zeta[model.v_perm], tau[model.v_perm]
    M, h = vehicle.dynamics_terms(model, data, x, zeta)
    iv = model.v_perm
    assert np.abs(M - pin.crba(model.pin, pd, xp)[np.ix_(model.v_inv, model.v_inv)]).max() < 1e-10
    assert np.abs(h[iv] - pin.nonLinearEffects(model.pin, pd, xp, vp)).max() < 1e-10
    acc = vehicle.forward_dynamics(model, data, x, zeta, tau)
    assert np.abs(acc[iv] - pin.aba(model.pin, pd, xp, vp, tp)).max() < 1e-9


def test_added_mass_of_the_straight_robot():
    """Straight robot: surge mass = Σm + α C_a Σ ρπr²L; heave = Σm + C_a Σ ρπr²L."""
    desc = vehicle.eelume_2020(base_link=1)
    model = vehicle.build(desc)
    M = vehicle.mass_matrix(model, vehicle.Data(model), vehicle.neutral())
    mf = sum(1000 * math.pi * lk.radius_m**2 * lk.length_m for lk in desc.links)
    assert M[0, 0] == pytest.approx(desc.total_mass_kg + 0.2 * mf, rel=1e-12)
    assert M[2, 2] == pytest.approx(desc.total_mass_kg + mf, rel=1e-12)
    assert np.allclose(M, M.T, atol=1e-12) and np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("base", [1, 5])
def test_kirchhoff_terms_do_no_work(base):
    """With drag and restoring off, ζᵀh = ½ζᵀṀζ (Ṁ along ζ by central differences): the velocity terms,
    J̇ terms included, exchange no energy, which is what conserves ½ζᵀMζ."""
    rng = np.random.default_rng(11)
    model = vehicle.build(vehicle.eelume_2020(base_link=base), vehicle.Hydro(drag=False, restoring=False))
    data = vehicle.Data(model)
    x, zeta, eps = _random_x(rng), rng.normal(size=14), 1e-6
    h = vehicle.bias(model, data, x, zeta)
    Mp = vehicle.mass_matrix(model, data, vehicle.integrate(model, x, eps * zeta))
    Mm = vehicle.mass_matrix(model, data, vehicle.integrate(model, x, -eps * zeta))
    half_mdot = 0.5 * zeta @ ((Mp - Mm) / (2 * eps)) @ zeta
    assert zeta @ h == pytest.approx(half_mdot, rel=1e-6, abs=1e-6)
    assert abs(zeta @ h) > 1.0  # not trivially zero


def test_restoring_forces():
    rng = np.random.default_rng(13)
    desc = vehicle.eelume_2020()
    x, zero = _random_x(rng), np.zeros(14)
    neutral = vehicle.build(desc, vehicle.Hydro())
    assert np.abs(vehicle.bias(neutral, vehicle.Data(neutral), x, zero)).max() < 1e-12
    heavy = vehicle.build(desc, vehicle.Hydro(buoyancy_factor=0.99))
    h = vehicle.bias(heavy, vehicle.Data(heavy), vehicle.neutral(), zero)
    net = 0.01 * desc.total_mass_kg * 9.81  # net weight, straight and level: heave force and a pitch moment
    p, _ = vehicle.link_poses(heavy, vehicle.Data(heavy), vehicle.neutral())
    pitch = -sum(0.01 * lk.mass_kg * 9.81 * p[i, 0] for i, lk in enumerate(desc.links))
    assert h[2] == pytest.approx(net, rel=1e-12) and h[4] == pytest.approx(pitch, rel=1e-9, abs=1e-12)
    assert np.abs(h[[0, 1, 3, 5]]).max() < 1e-10 and abs(pitch) > 0.01
    # CG 1 cm below CB, rolled by phi: righting moment −W z_g sin(phi) about the base x axis
    low = vehicle.build(desc, vehicle.Hydro(cg_offset_m=0.01))
    phi = 0.2
    xr = vehicle.configuration(quaternion=[math.sin(phi / 2), 0, 0, math.cos(phi / 2)])
    h = vehicle.bias(low, vehicle.Data(low), xr, zero)
    assert h[3] == pytest.approx(desc.total_mass_kg * 9.81 * 0.01 * math.sin(phi), rel=1e-12)
