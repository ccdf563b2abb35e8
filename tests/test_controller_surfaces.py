"""controller.surfaces: the errors (2.9)/(2.12), T(p_tilde) of (3.4), the surfaces' defining properties."""

import math

import numpy as np
import pytest

from controller import surfaces as sf
from controller.laws import HosmoTerms, TrackingError


def traj(t):
    """A smooth actual and desired motion: (x, zeta, position_d, quat_d, q_d, vel_d, omega_d, qdot_d)."""
    a = np.array([0.3 * math.sin(0.7 * t), 0.2 * math.cos(0.5 * t), 1.0 + 0.8 * math.sin(0.3 * t)])
    da = np.array([0.21 * math.cos(0.7 * t), -0.1 * math.sin(0.5 * t), 0.24 * math.cos(0.3 * t)])
    ad = np.array([0.1 * math.cos(0.4 * t), -0.15 * math.sin(0.6 * t), 0.5 - 0.4 * t])
    dad = np.array([-0.04 * math.sin(0.4 * t), -0.09 * math.cos(0.6 * t), -0.4])
    pos = np.array([math.sin(t), 0.5 * t, -1.0 + 0.1 * math.cos(2 * t)])
    dpos = np.array([math.cos(t), 0.5, -0.2 * math.sin(2 * t)])
    pd = np.array([0.3 * t, math.cos(0.5 * t), -0.8])
    dpd = np.array([0.3, -0.5 * math.sin(0.5 * t), 0.0])
    q = 0.4 * np.sin(0.3 * t + np.arange(8))
    dq = 0.12 * np.cos(0.3 * t + np.arange(8))
    qd = 0.2 * np.cos(0.2 * t + np.arange(8))
    dqd = -0.04 * np.sin(0.2 * t + np.arange(8))
    p = sf.quaternion_from_euler(a)
    R = sf.quat_to_matrix(p)
    x = np.concatenate([pos, p, q])
    zeta = np.concatenate([R.T @ dpos, sf.euler_rate_inverse(a) @ da, dq])
    return x, zeta, pd, sf.quaternion_from_euler(ad), qd, dpd, sf.euler_rate_inverse(ad) @ dad, dqd


@pytest.mark.parametrize("t", [0.0, 1.3, 4.7])
def test_x2_is_the_time_derivative_of_x1(t):
    """(3.4): x_tilde_2 = T(p_tilde) zeta_tilde = d/dt x_tilde_1, the property the surfaces (3.5), (4.6)
    rest on (it holds exactly with this module's error quaternion and frames, see its docstring)."""
    h = 1e-5
    err = sf.tracking_error(*traj(t))
    xp = sf.tracking_error(*traj(t + h)).xi_tilde
    xm = sf.tracking_error(*traj(t - h)).xi_tilde
    np.testing.assert_allclose(sf.t_apply(err, err.zeta - err.zeta_d), (xp - xm) / (2 * h), atol=1e-8)


def test_error_signs_agree_with_position_and_joints():
    """A base yawed +0.2 rad past its reference gives eps_z = +sin(0.1), like eta1 - eta1_d and q - q_d."""
    x = np.r_[0.5, 0.0, -1.0, sf.quaternion_from_euler([0.0, 0.0, 0.2]), np.full(8, 0.1)]
    err = sf.tracking_error(x, np.zeros(14), [0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0], np.zeros(8))
    np.testing.assert_allclose(err.xi_tilde[:3], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(err.xi_tilde[3:6], [0.0, 0.0, math.sin(0.1)], atol=1e-15)
    np.testing.assert_allclose(err.xi_tilde[6:], 0.1)
    assert err.eta_tilde == pytest.approx(math.cos(0.1))


def test_t_inverse_inverts_t():
    err = sf.tracking_error(*traj(2.0))
    v = np.random.default_rng(0).normal(size=14)
    np.testing.assert_allclose(sf.t_inverse_apply(err, sf.t_apply(err, v)), v, atol=1e-12)


def quat_step(p, omega, dt):
    th = np.linalg.norm(omega) * dt
    ax = omega / np.linalg.norm(omega) if th > 0 else np.zeros(3)
    out = sf.quat_multiply(p, np.r_[math.sin(th / 2) * ax, math.cos(th / 2)])
    return out / np.linalg.norm(out)


def test_virtual_reference_surface_makes_every_error_converge():
    """On sigma = 0 of (6.43), zeta = zeta_r: eta1_tilde and q_tilde decay as exp(-K t) (6.50a, c) and the
    orientation error goes to zero (6.50b), here from a 150 deg error about a tilted axis."""
    kp, kq = np.full(3, 0.5), np.full(8, 0.8)
    ax = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    p = np.r_[math.sin(math.radians(75)) * ax, math.cos(math.radians(75))]
    x = np.r_[1.0, -0.5, -0.2, p, np.full(8, 0.5)]
    pos_d, p_d, q_d = np.array([0.0, 0.0, -1.0]), np.array([0, 0, 0, 1.0]), np.zeros(8)
    e0 = x[:3] - pos_d
    dt, T = 1e-3, 12.0
    angles = []
    for _ in range(int(T / dt)):
        err = sf.tracking_error(x, np.zeros(14), pos_d, p_d, q_d)
        zr = sf.zeta_r_virtual(err, kp, kq)
        angles.append(2 * math.asin(min(1.0, np.linalg.norm(err.xi_tilde[3:6]))))
        x[:3] += dt * err.rotation @ zr[:3]
        x[3:7] = quat_step(x[3:7], zr[3:6], dt)
        x[7:] += dt * zr[6:]
    steps = int(T / dt)  # explicit Euler of x_dot = -K x is exactly (1 - K dt)^steps ~ exp(-K T)
    np.testing.assert_allclose(x[:3] - pos_d, e0 * (1 - 0.5 * dt) ** steps, rtol=1e-9)
    np.testing.assert_allclose(x[7:], 0.5 * (1 - 0.8 * dt) ** steps, rtol=1e-9)
    assert (1 - 0.5 * dt) ** steps == pytest.approx(math.exp(-0.5 * T), rel=2e-3)
    assert angles[0] == pytest.approx(math.radians(150), rel=1e-9)
    assert np.all(np.diff(angles) <= 1e-12) and angles[-1] < 0.01


def test_surfaces_are_their_formulas():
    err = sf.tracking_error(*traj(0.7))
    expected = err.xi_tilde + sf.t_apply(err, err.zeta - err.zeta_d)
    np.testing.assert_allclose(sf.sigma_quaternion(err), expected)
    zr = np.linspace(0, 1, 14)
    sig, out = sf.surface("srmtp", err._replace(zeta_r=zr))
    np.testing.assert_allclose(sig, err.zeta - zr)
    kp, kq = np.full(3, 2.0), np.full(8, 3.0)
    sig, zrv = sf.surface("virtual", err, kp, kq)
    lam_xi = np.r_[
        2.0 * err.rotation.T @ err.xi_tilde[:3],
        np.sign(err.eta_tilde) * err.xi_tilde[3:6],
        3.0 * err.xi_tilde[6:],
    ]
    np.testing.assert_allclose(zrv, err.zeta_d - lam_xi)
    np.testing.assert_allclose(sig, err.zeta - zrv)
    zr3 = sf.zeta_r_virtual(err, kp, kq, 3.0)  # K_o (our option; 1 is (6.43))
    np.testing.assert_allclose(zr3[3:6], err.zeta_d[3:6] - 3.0 * np.sign(err.eta_tilde) * err.xi_tilde[3:6])
    r = np.random.default_rng(1)
    h = HosmoTerms(*(r.normal(size=14) for _ in range(8)), np.eye(14))
    expected = h.x1_hat - h.x1_d + h.x2_hat - h.x1_d_dot
    np.testing.assert_allclose(sf.sigma_hosmo(err._replace(hosmo=h)), expected)


def test_euler_helpers():
    e = np.array([0.3, -0.4, 2.5])
    np.testing.assert_allclose(sf.euler_from_quaternion(sf.quaternion_from_euler(e)), e, atol=1e-12)
    Rz = np.array([[math.cos(2.5), -math.sin(2.5), 0], [math.sin(2.5), math.cos(2.5), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(-0.4), 0, math.sin(-0.4)], [0, 1, 0], [-math.sin(-0.4), 0, math.cos(-0.4)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(0.3), -math.sin(0.3)], [0, math.sin(0.3), math.cos(0.3)]])
    np.testing.assert_allclose(sf.quat_to_matrix(sf.quaternion_from_euler(e)), Rz @ Ry @ Rx, atol=1e-12)
    np.testing.assert_allclose(sf.je_inverse(e) @ sf.je_matrix(e), np.eye(14), atol=1e-12)
    de = np.array([0.1, 0.2, -0.3])
    h = 1e-6
    num = (sf.euler_rate_inverse(e + h * de) - sf.euler_rate_inverse(e - h * de)) / (2 * h)
    np.testing.assert_allclose(sf.euler_rate_inverse_dot(e, de), num, atol=1e-8)
    with pytest.raises(ValueError, match="singularity"):
        sf.euler_rate_matrix(np.array([0.0, math.pi / 2, 0.0]))


def test_euler_error_is_wrapped():
    x = np.r_[0, 0, 0, sf.quaternion_from_euler([0, 0, math.radians(179)]), np.zeros(8)]
    err = sf.tracking_error_euler(x, np.zeros(14), np.zeros(3), [0, 0, math.radians(-179)], np.zeros(8))
    assert err.xi_tilde[5] == pytest.approx(math.radians(-2))


def test_bad_input_is_refused_by_name():
    x, zeta, pd, qd, q_d, *_ = traj(0.0)
    with pytest.raises(ValueError, match="quaternion norm"):
        sf.tracking_error(np.r_[x[:3], 2 * x[3:7], x[7:]], zeta, pd, qd, q_d)
    with pytest.raises(ValueError, match="zeta"):
        sf.tracking_error(x, np.full(14, np.nan), pd, qd, q_d)
    with pytest.raises(ValueError, match="quaternion_d"):
        sf.tracking_error(x, zeta, pd, [0, 0, 0, 2.0], q_d)
    with pytest.raises(ValueError, match="q_d"):
        sf.tracking_error(x, zeta, pd, qd, np.zeros(7))
    with pytest.raises(ValueError, match="unknown kind"):
        sf.surface("lyapunov", TrackingError(np.zeros(14), np.zeros(14)))
    with pytest.raises(ValueError, match="HosmoTerms"):
        sf.sigma_hosmo(TrackingError(np.zeros(14), np.zeros(14)))
