"""controller.allocation: feasible wrenches reproduced, I-shape roll reported, limits respected."""

import numpy as np
import pytest

import vehicle
from controller.allocation import AllocationParams, allocate, thrust_to_command

C_SHAPE = np.radians([45, 0, 45, 0, 45, 0, 45, 0.0])


@pytest.fixture(scope="module")
def robot():
    desc = vehicle.eelume_2020()
    model = vehicle.build(desc, vehicle.Hydro())
    return desc, model, vehicle.Data(model)


def T_at(robot, q):
    _, model, data = robot
    return vehicle.thrust_matrix(model, data, vehicle.configuration((0, 0, -1), (0, 0, 0, 1), q))


def test_feasible_wrench_is_reproduced_exactly(robot):
    desc = robot[0]
    T = T_at(robot, C_SHAPE)
    p = AllocationParams.from_description(desc)
    rng = np.random.default_rng(0)
    for _ in range(20):
        w = rng.uniform(-1, 1, 6) * np.array([40, 40, 40, 10, 20, 20])
        f_feasible = np.linalg.pinv(T) @ w
        if np.abs(f_feasible).max() > 60:
            continue
        a = allocate(np.r_[w, np.zeros(8)], T, p)
        assert np.allclose(T @ a.thrust, w, atol=1e-9)
        assert np.abs(a.wrench_error).max() < 1e-9
        assert np.abs(a.thrust).max() <= 60.0


def test_redistribution_reaches_a_wrench_that_plain_pinv_would_clip(robot):
    desc = robot[0]
    T = T_at(robot, C_SHAPE)
    p = AllocationParams.from_description(desc)
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(300):
        f_true = rng.uniform(-60, 60, 12)  # any wrench T f with |f| <= 60 is feasible by construction
        w = T @ f_true
        f_pinv = np.linalg.pinv(T) @ w
        if np.abs(f_pinv).max() <= 62:
            continue
        clipped_err = np.linalg.norm(w - T @ np.clip(f_pinv, -60, 60))
        a = allocate(np.r_[w, np.zeros(8)], T, p)
        assert np.abs(a.thrust).max() <= 60.0 + 1e-9
        assert np.linalg.norm(a.wrench_error) <= clipped_err + 1e-9
        hits += 1
    assert hits > 10


def test_i_shape_roll_request_gives_finite_thrust_and_reports_roll_error(robot):
    desc = robot[0]
    T = T_at(robot, np.zeros(8))
    assert np.linalg.svd(T, compute_uv=False)[-1] < 1e-9  # the straight robot has no roll authority
    p = AllocationParams.from_description(desc)
    w = np.array([5.0, -3.0, 8.0, 10.0, 2.0, -1.0])  # 10 Nm of roll among feasible components
    a = allocate(np.r_[w, np.zeros(8)], T, p)
    assert np.all(np.isfinite(a.thrust)) and np.abs(a.thrust).max() <= 60.0
    assert abs(a.wrench_error[3] - 10.0) < 1e-6  # the whole roll request is reported missing
    assert np.abs(a.wrench_error[[0, 1, 2, 4, 5]]).max() < 1e-6  # everything else is delivered
    # slightly bent: roll authority is tiny; the damped inverse keeps the thrust bounded
    T_b = T_at(robot, np.radians([0.5, 0, 0.5, 0, 0.5, 0, 0.5, 0]))
    smin = np.linalg.svd(T_b, compute_uv=False)[-1]
    assert 0 < smin < 0.05
    a_b = allocate(np.r_[0, 0, 0, 10.0, 0, 0, np.zeros(8)], T_b, p)
    assert np.abs(np.linalg.pinv(T_b) @ [0, 0, 0, 10.0, 0, 0]).max() > 100  # undamped would ask > 100 N
    assert np.abs(a_b.thrust).max() <= 60.0 and a_b.wrench_error[3] > 1.0


def test_joint_torques_pass_through_and_are_limited(robot):
    desc = robot[0]
    T = T_at(robot, C_SHAPE)
    tq = np.array([1.0, -2.0, 20.0, -30.0, 0.5, 16.0, -16.0, 3.0])
    a = allocate(np.r_[np.zeros(6), tq], T, AllocationParams.from_description(desc))
    assert np.array_equal(a.joint_torque, np.clip(tq, -16, 16))
    assert a.torque_limited.tolist() == [False, False, True, True, False, False, False, False]


def test_driver_map_and_bad_input():
    assert np.allclose(thrust_to_command(np.array([30.0, -60.0, 90.0]), np.full(3, 60.0)), [50, -100, 100])
    p = AllocationParams(f_max=(60.0,) * 12)
    with pytest.raises(ValueError, match="tau"):
        allocate(np.r_[np.nan, np.zeros(13)], np.zeros((6, 12)), p)
    with pytest.raises(ValueError, match="T has shape"):
        allocate(np.zeros(14), np.zeros((6, 7)), p)
    with pytest.raises(ValueError, match="f_max"):
        AllocationParams(f_max=(60.0, -1.0))
