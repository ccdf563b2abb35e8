"""controller.srmtp: null-space projectors, damped pseudo-inverses, task convergence with zeta = zeta_r."""

import numpy as np
import pytest

from controller.srmtp import SrmtpParams, Task, damped_pinv, null_projector, srmtp


def test_projector_annihilates_task_jacobian():
    rng = np.random.default_rng(0)
    for rows in (2, 6, 8):
        J1 = rng.normal(size=(rows, 14))
        N1 = null_projector(J1)
        assert np.abs(J1 @ N1).max() < 1e-12
        assert np.allclose(N1 @ N1, N1, atol=1e-12) and np.allclose(N1, N1.T, atol=1e-12)
        assert np.isclose(np.trace(N1), 14 - rows)


def test_damped_pinv_is_exact_away_from_singularity_and_bounded_near_it():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(6, 14))
    assert np.allclose(damped_pinv(J), J.T @ np.linalg.inv(J @ J.T), atol=1e-10)
    # drive one singular value to zero: the undamped inverse blows up like 1/s, the damped one stays bounded
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    p = SrmtpParams(eps=0.05, lambda_max=0.05)
    norms = []
    for smin in (1e-2, 1e-4, 1e-6, 0.0):
        Js = (U * np.r_[s[:-1], smin]) @ Vt
        norms.append(np.linalg.norm(damped_pinv(Js, p), 2))
    assert max(norms) <= 1.0 / (2 * 0.05 * np.sqrt(1 - (1e-2 / 0.05) ** 2)) + 1e-9  # max of s/(s^2+l^2)
    assert np.linalg.norm(np.linalg.pinv((U * np.r_[s[:-1], 1e-6]) @ Vt), 2) > 1e5


def test_lower_priority_task_does_not_disturb_higher():
    rng = np.random.default_rng(2)
    J1, J2 = rng.normal(size=(6, 14)), rng.normal(size=(6, 14))
    t1 = Task(np.zeros(6), J1, 0.5, level=1)
    t2 = Task(rng.normal(size=6), J2, 0.5, level=2)
    zr = srmtp([t1, t2])
    assert np.abs(J1 @ zr).max() < 1e-12  # task 1 at its set-point stays there
    assert np.linalg.norm(J2 @ zr) > 0.1  # while task 2 moves


def test_linear_tasks_converge_with_zeta_equal_zeta_r():
    """chi_i = A_i s for a 14-dim state s: s_dot = zeta_r drives all task errors to zero (7.19)."""
    rng = np.random.default_rng(3)
    A1, A2, A3 = rng.normal(size=(6, 14)), rng.normal(size=(2, 14)), rng.normal(size=(2, 14))
    d1, d2, d3 = rng.normal(size=6), rng.normal(size=2), rng.normal(size=2)
    s = np.zeros(14)
    L1 = np.array([0.5, 0.5, 0.5, 0.1, 0.5, 0.5])
    for _ in range(6000):  # 60 s at 100 Hz
        tasks = [Task(d1 - A1 @ s, A1, L1, 1), Task(d2 - A2 @ s, A2, 0.5, 2), Task(d3 - A3 @ s, A3, 0.5, 2)]
        s = s + 0.01 * srmtp(tasks)
    for A, d in ((A1, d1), (A2, d2), (A3, d3)):
        assert np.linalg.norm(d - A @ s) < 1e-2


def test_bad_tasks_raise():
    with pytest.raises(ValueError, match="jacobian"):
        Task(np.zeros(3), np.zeros((2, 14)), 1.0)
    with pytest.raises(ValueError, match="not finite"):
        Task(np.array([np.nan, 0.0]), np.zeros((2, 14)), 1.0, name="front")
    with pytest.raises(ValueError, match="gain"):
        Task(np.zeros(2), np.zeros((2, 14)), np.ones(3))
    with pytest.raises(ValueError, match="no tasks"):
        srmtp([])


# --- on the vehicle's kinematics ------------------------------------------------------------------------

import vehicle  # noqa: E402
from controller.so3 import euler_zyx, log3, matrix_to_quat, quat_to_matrix, rotation_zyx  # noqa: E402
from controller.srmtp import centre_jacobian, pitch_yaw_task, pose_task  # noqa: E402

C_SHAPE = np.radians([45, 0, 45, 0, 45, 0, 45, 0.0])


def _robot(desc):
    model = vehicle.build(desc, vehicle.Hydro())
    return model, vehicle.Data(model)


def test_front_back_tasks_of_2_13_converge_with_zeta_equal_zeta_r():
    """(2.13) with zeta = zeta_r: task 1 decays at Lambda_1 = 0.5; task 2 at the smallest eigenvalue of
    J_2 N_1 J_2^+ Lambda_2 (its block of P in (7.16)), which for this geometry is slow but positive."""
    model, data = _robot(vehicle.eelume_2020())
    x = vehicle.configuration((0, 0, -1), (0, 0, 0, 1), C_SHAPE)
    q_d = C_SHAPE + np.radians([-10, 8, 5, -6, 10, 5, -8, 6])
    xd = vehicle.configuration((0.3, -0.2, -0.8), matrix_to_quat(rotation_zyx(0.0, 0.05, 0.2)), q_d)
    (pf_d, Rf_d), (pb_d, Rb_d) = vehicle.end_poses(model, data, xd)
    e1_hist, e2_hist = [], []
    dt = 0.01
    for k in range(6001):  # 60 s
        (pf, Rf), (pb, Rb) = vehicle.end_poses(model, data, x)
        Jf = vehicle.front_end_jacobian(model, data, x)
        Jb = vehicle.back_end_jacobian(model, data, x)
        t1 = pose_task(pf, Rf, Jf, pf_d, Rf_d, 0.5, level=1)
        t2 = pose_task(pb, Rb, Jb, pb_d, Rb_d, 0.5, level=2)
        if k == 0:
            N1 = null_projector(Jf)
            assert np.abs(Jf @ N1).max() < 1e-10  # J_1 N_1 = 0 on the real front-end Jacobian
        e1_hist.append(np.linalg.norm(t1.error))
        e2_hist.append(np.linalg.norm(t2.error))
        x = vehicle.integrate(model, x, srmtp([t1, t2]) * dt)
    assert e1_hist[0] > 0.3 and e1_hist[-1] < 1e-4
    assert e1_hist[1000] < 0.02 * e1_hist[0]  # ~exp(-0.5 * 10 s)
    assert e2_hist[-1] < 0.03 * e2_hist[0]
    assert np.all(np.diff(e2_hist[3000:]) < 0)  # still decreasing, monotonically
    lam_min = np.linalg.eigvals(Jb @ null_projector(Jf) @ damped_pinv(Jb) * 0.5).real.min()
    rate = np.log(e2_hist[3000] / e2_hist[6000]) / 30.0
    assert lam_min > 0 and abs(rate - lam_min) < 0.25 * lam_min, (rate, lam_min)


def test_centre_and_pitch_yaw_tasks_of_7_29_converge():
    model, data = _robot(vehicle.eelume_2016(base_link=5))
    x = vehicle.configuration((0, 0, -0.7), (0, 0, 0, 1), C_SHAPE)
    pos_d, R_d = np.array([0.2, 0.1, -0.5]), rotation_zyx(0.0, np.radians(10), np.radians(15))
    front_d, back_d = (np.radians(-5), np.radians(60)), (np.radians(8), np.radians(-50))
    L1 = np.array([0.5, 0.5, 0.5, 0.1, 0.5, 0.5])
    dt = 0.01
    for _ in range(8000):  # 80 s: the roll gain of 0.1 is the slowest mode
        R = quat_to_matrix(x[3:7])
        (pf, Rf), (pb, Rb) = vehicle.end_poses(model, data, x)
        tasks = [
            pose_task(x[:3], R, centre_jacobian(), pos_d, R_d, L1, level=1),
            pitch_yaw_task(Rf, vehicle.front_end_jacobian(model, data, x), *front_d, 0.5, level=2),
            pitch_yaw_task(Rb, vehicle.back_end_jacobian(model, data, x), *back_d, 0.5, level=2),
        ]
        x = vehicle.integrate(model, x, srmtp(tasks) * dt)
    assert np.linalg.norm(x[:3] - pos_d) < 1e-3
    assert np.linalg.norm(log3(quat_to_matrix(x[3:7]).T @ R_d)) < 2e-3
    (pf, Rf), (pb, Rb) = vehicle.end_poses(model, data, x)
    assert np.allclose(euler_zyx(Rf)[1:], front_d, atol=2e-3)
    assert np.allclose(euler_zyx(Rb)[1:], back_d, atol=2e-3)


def test_output_stays_bounded_near_a_singularity():
    """Front-end orientation from the joints alone: no joint rolls, so the straight robot's J has no roll."""
    model, data = _robot(vehicle.eelume_2020())
    err = np.array([0.2, 0.0, 0.0])  # a 0.2 rad roll request
    bounds, smins = [], []
    for bend_deg in (5.0, 0.5, 0.05, 0.0):
        x = vehicle.configuration((0, 0, -1), (0, 0, 0, 1), np.radians([bend_deg] * 8))
        J = np.zeros((3, 14))
        J[:, 6:] = vehicle.front_end_jacobian(model, data, x)[3:6, 6:]  # base fixed: a manipulator task
        smins.append(np.linalg.svd(J, compute_uv=False)[-1])
        zr = srmtp([Task(err, J, 0.5)])
        assert np.all(np.isfinite(zr))
        bounds.append(np.linalg.norm(zr))
        if bend_deg == 0.05:
            undamped = np.linalg.norm(np.linalg.pinv(J) @ (0.5 * err))
    assert smins[2] < 1e-3 and smins[3] < 1e-12
    # with lambda_max = eps, ||J^+|| <= 1/eps for every s_min: the output is bounded by |L e| / eps
    assert max(bounds) <= 0.1 / SrmtpParams().eps + 1e-9
    assert undamped > 100.0 and undamped > 50 * bounds[2]  # J^T (J J^T)^-1 blows up like 1 / s_min
