"""vehicle.model + vehicle.kinematics: the Pinocchio tree, link poses, Jacobians, T(q)."""

import numpy as np
import pinocchio as pin
import pytest

import vehicle

DEG = np.pi / 180
C_SHAPE = np.array([45, 0, 45, 0, 45, 0, 45, 0]) * DEG


def _random_x(rng, q_scale=0.6):
    quat = rng.normal(size=4)
    return vehicle.configuration(
        rng.normal(size=3), quat / np.linalg.norm(quat), rng.uniform(-1, 1, 8) * q_scale
    )


def _fd_twist(model, data, x, zeta, eps=1e-6):
    """Body twists of the link centres by central differences of the poses along x ⊕ ±eps ζ."""
    pp, Rp = vehicle.link_poses(model, data, vehicle.integrate(model, x, eps * zeta))
    pm, Rm = vehicle.link_poses(model, data, vehicle.integrate(model, x, -eps * zeta))
    p0, R0 = vehicle.link_poses(model, data, x)
    v = np.einsum("nji,nj->ni", R0, (pp - pm) / (2 * eps))
    w = np.array([pin.log3(Rm[i].T @ Rp[i]) / (2 * eps) for i in range(9)])
    return np.hstack([v, w])


@pytest.mark.parametrize("base", [1, 5])
def test_link_jacobians_by_finite_differences(base):
    rng = np.random.default_rng(3)
    model = vehicle.build(vehicle.eelume_2020(base_link=base))
    data = vehicle.Data(model)
    x, zeta = _random_x(rng), rng.normal(size=14)
    J = vehicle.link_jacobians(model, data, x)
    nu = np.einsum("nij,j->ni", J, zeta)
    assert np.abs(nu - _fd_twist(model, data, x, zeta)).max() < 1e-7
    assert np.allclose(nu, vehicle.link_twists(model, data, x, zeta), atol=1e-12)
    # the base link's own Jacobian is [I 0] in the base columns
    assert np.allclose(J[base - 1][:, :6], np.eye(6)) and np.allclose(J[base - 1][:, 6:], 0)


def test_end_jacobians_by_finite_differences():
    rng = np.random.default_rng(4)
    model = vehicle.build(vehicle.eelume_2020())
    data = vehicle.Data(model)
    x, zeta, eps = _random_x(rng), rng.normal(size=14), 1e-6
    Jf, Jb = vehicle.front_end_jacobian(model, data, x), vehicle.back_end_jacobian(model, data, x)
    ends = [vehicle.end_poses(model, data, vehicle.integrate(model, x, s * eps * zeta)) for s in (1, -1)]
    (_, Rf), (_, Rb) = vehicle.end_poses(model, data, x)
    for k, (J, R) in enumerate([(Jf, Rf), (Jb, Rb)]):
        (pp, Rp), (pm, Rm) = ends[0][k], ends[1][k]
        fd = np.concatenate([R.T @ (pp - pm) / (2 * eps), pin.log3(Rm.T @ Rp) / (2 * eps)])
        assert np.abs(J @ zeta - fd).max() < 1e-7


@pytest.mark.parametrize("make", [vehicle.eelume_2020, vehicle.eelume_2016])
@pytest.mark.parametrize("base", [1, 5])
def test_thrust_matrix_rank(make, base):
    """(2.2): T(q) has full rank 6 in the C-shape; in the I-shape its roll row is zero and its rank is 5."""
    model = vehicle.build(make(base_link=base))
    data = vehicle.Data(model)
    T_i = vehicle.thrust_matrix(model, data, vehicle.neutral())
    T_c = vehicle.thrust_matrix(model, data, vehicle.configuration(q=C_SHAPE))
    sv_i = np.linalg.svd(T_i, compute_uv=False)
    assert np.abs(T_i[3]).max() < 1e-12
    assert np.linalg.matrix_rank(T_i, tol=1e-9) == 5 and sv_i[4] > 0.1
    assert np.linalg.matrix_rank(T_c, tol=1e-9) == 6
    assert np.linalg.svd(T_c, compute_uv=False)[5] > 0.05


def test_thruster_jacobian_is_the_power_of_each_thrust():
    """Column k of B(q) is the generalized force of 1 N on thruster k: Bᵀζ = d_k · v_point (virtual power)."""
    rng = np.random.default_rng(5)
    desc = vehicle.eelume_2020()
    model = vehicle.build(desc)
    data = vehicle.Data(model)
    x, zeta = _random_x(rng), rng.normal(size=14)
    B = vehicle.thruster_jacobian(model, data, x)
    nu = vehicle.link_twists(model, data, x, zeta)
    for k, th in enumerate(desc.thrusters):
        v, w = nu[th.link - 1, :3], nu[th.link - 1, 3:]
        v_point = v + np.cross(w, [th.position_m, 0, 0])
        assert B[:, k] @ zeta == pytest.approx(np.dot(th.direction, v_point), abs=1e-12)
    # in the C-shape the thrusters also load the joints (the coupling (2.2) leaves out)
    Bc = vehicle.thruster_jacobian(model, data, vehicle.configuration(q=C_SHAPE))
    assert np.abs(Bc[6:]).max() > 0.1
