"""vehicle.model: the programmatic Pinocchio tree (base link 1 or 5), configuration helpers, integrate."""

import numpy as np
import pinocchio as pin
import pytest

import vehicle


def _random_x(rng, q_scale=0.6):
    quat = rng.normal(size=4)
    q = rng.uniform(-1, 1, 8) * q_scale
    return vehicle.configuration(rng.normal(size=3), quat / np.linalg.norm(quat), q)


def _chain_poses(desc, x):
    """Reference link-centre poses by walking the chain from link 1 in plain numpy (thesis geometry)."""
    base = desc.base_link - 1
    R = [None] * 9
    p = [None] * 9
    R[base] = pin.Quaternion(x[6], x[3], x[4], x[5]).toRotationMatrix()
    p[base] = x[:3].copy()
    q = x[7:]

    def rot(axis, angle):
        return pin.exp3(angle * (np.array([0, 1.0, 0]) if axis == "y" else np.array([0, 0, 1.0])))

    L = [link.length_m for link in desc.links]
    for j in range(base, 8):  # forward
        R[j + 1] = R[j] @ rot(desc.joint_axes[j], q[j])
        p[j + 1] = p[j] + R[j] @ [L[j] / 2, 0, 0] + R[j + 1] @ [L[j + 1] / 2, 0, 0]
    for j in range(base - 1, -1, -1):  # backward
        R[j] = R[j + 1] @ rot(desc.joint_axes[j], q[j]).T
        p[j] = p[j + 1] - R[j + 1] @ [L[j + 1] / 2, 0, 0] - R[j] @ [L[j] / 2, 0, 0]
    return np.array(p), np.array(R)


@pytest.mark.parametrize("base", [1, 5])
def test_link_poses_match_the_chain(base):
    rng = np.random.default_rng(1)
    desc = vehicle.eelume_2020(base_link=base)
    model = vehicle.build(desc)
    data = vehicle.Data(model)
    for _ in range(5):
        x = _random_x(rng)
        p, R = vehicle.link_poses(model, data, x)
        p_ref, R_ref = _chain_poses(desc, x)
        assert np.abs(p - p_ref).max() < 1e-12 and np.abs(R - R_ref).max() < 1e-12


def test_base_1_and_base_5_agree():
    rng = np.random.default_rng(2)
    m1 = vehicle.build(vehicle.eelume_2016(base_link=1))
    m5 = vehicle.build(vehicle.eelume_2016(base_link=5))
    d1, d5 = vehicle.Data(m1), vehicle.Data(m5)
    for _ in range(5):
        x1 = _random_x(rng)
        p1, R1 = vehicle.link_poses(m1, d1, x1)
        quat5 = pin.Quaternion(R1[4]).coeffs()  # [x, y, z, w]
        x5 = vehicle.configuration(p1[4], quat5, x1[7:])
        p5, R5 = vehicle.link_poses(m5, d5, x5)
        assert np.abs(p1 - p5).max() < 1e-12 and np.abs(R1 - R5).max() < 1e-12
    # the total length of the straight robot, end to end
    (pf, _), (pb, _) = vehicle.end_poses(m5, d5, vehicle.neutral())
    assert np.linalg.norm(pf - pb) == pytest.approx(vehicle.eelume_2016().total_length_m, abs=1e-12)


def test_integrate_keeps_unit_quaternion_and_bad_input_is_named():
    model = vehicle.build(vehicle.eelume_2020())
    x = vehicle.integrate(model, vehicle.neutral(), np.r_[0, 0, 0, 1.0, 2.0, 3.0, np.zeros(8)])
    assert np.linalg.norm(x[3:7]) == pytest.approx(1.0, abs=1e-14)
    with pytest.raises(ValueError, match="x: expected shape"):
        vehicle.link_poses(model, vehicle.Data(model), np.zeros(14))
    with pytest.raises(ValueError, match="q: non-finite"):
        vehicle.configuration(q=[np.nan] * 8)
