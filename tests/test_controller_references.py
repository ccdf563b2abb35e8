"""controller.references: the third-order filter against its analytic step response, tick-rate independence,
consistent derivatives, the quaternion reference, joint patterns and the `[reference]` section."""

import math

import numpy as np
import pytest

from bus.config import ConfigError
from controller import surfaces as sf
from controller.references import Reference, Schedule, sample_path, shape_joints


def step_schedule(omega=0.3, damping=1.0):
    values = np.zeros((2, 14))
    values[1, 0] = 2.0
    values[1, 5] = math.radians(30)
    return Schedule(np.array([0.0, 10.0]), values, omega, damping)


def test_step_response_is_the_analytic_one():
    """zeta = 1: omega^3/(s + omega)^3, step response 1 - exp(-w t)(1 + w t + (w t)^2 / 2)."""
    w = 0.3
    ref = Reference(step_schedule(w))
    for t in (10.0, 12.5, 20.0, 40.0, 100.0):
        s = ref.update(t)
        tau = w * (t - 10.0)
        expected = 2.0 * (1 - math.exp(-tau) * (1 + tau + tau * tau / 2))
        assert s.position[0] == pytest.approx(expected, abs=1e-12)
        assert s.velocity[0] == pytest.approx(2.0 * w * math.exp(-tau) * tau * tau / 2, abs=1e-12)


def test_exact_integration_does_not_depend_on_the_tick_rate():
    sch = Schedule.from_mapping(
        {
            "times_s": [0, 3.3, 7.1],
            "x_m": [0, 1, -1],
            "yaw_deg": [0, 45, 10],
            "pattern": "moving_head",
            "pattern_start_s": 5.05,
            "pattern_period_s": 2.0,
        }
    )
    fine = sample_path(sch, np.arange(0, 20.0001, 0.01))[-1]
    coarse = sample_path(sch, np.arange(0, 20.0001, 0.5))[-1]
    rng = np.random.default_rng(0)
    odd = sample_path(sch, np.r_[0, np.sort(rng.uniform(0, 20, 300)), 20.0])[-1]
    for other in (coarse, odd):
        for a, b in zip(fine[1:], other[1:], strict=True):
            np.testing.assert_allclose(a, b, atol=1e-11)


def test_derivatives_are_consistent_and_the_filter_settles_without_overshoot():
    ref = Reference(step_schedule(0.5, 1.0))
    ts = np.arange(0.0, 40.0, 0.002)
    S = [ref.update(t) for t in ts]
    x = np.array([s.position[0] for s in S])
    v = np.array([s.velocity[0] for s in S])
    a = np.array([s.acceleration[0] for s in S])
    np.testing.assert_allclose(np.gradient(x, ts)[1:-1], v[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(v, ts)[1:-1], a[1:-1], atol=5e-3)  # a jumps at the step
    assert np.all(np.diff(x) >= -1e-15) and x.max() <= 2.0 and x[-1] == pytest.approx(2.0, abs=1e-3)


def test_quaternion_reference_and_angular_velocity():
    """Integrating omega_d (desired body frame) reproduces the quaternion of the filtered Euler angles."""
    sch = Schedule.from_mapping(
        {
            "times_s": [0, 1],
            "roll_deg": [0, 20],
            "pitch_deg": [0, -15],
            "yaw_deg": [0, 120],
            "omega_rad_s": 1.0,
        }
    )
    ref = Reference(sch)
    dt = 1e-3
    p = ref.update(0.0).quaternion
    s = ref.sample()
    for k in range(1, 8001):
        om = s.omega
        s = ref.update(k * dt)
        om = 0.5 * (om + s.omega)
        th = np.linalg.norm(om) * dt
        if th > 0:
            p = sf.quat_multiply(p, np.r_[math.sin(th / 2) * om / np.linalg.norm(om), math.cos(th / 2)])
    assert abs(abs(p @ s.quaternion) - 1.0) < 1e-9
    np.testing.assert_allclose(sf.euler_from_quaternion(s.quaternion), s.euler, atol=1e-12)
    np.testing.assert_allclose(s.euler, np.radians([20, -15, 120]), rtol=0.04)  # 7 s after the step
    h = 1e-4
    r2 = Reference(sch)
    w0, w1 = r2.update(2.0).omega, r2.update(2.0 + h).omega
    np.testing.assert_allclose(r2.update(2.0 + h).omega_dot, (w1 - w0) / h, atol=1e-4)


def test_shapes_and_moving_head_follow_section_2_3_3():
    np.testing.assert_allclose(np.degrees(shape_joints("c_shape")), [45, 0, 45, 0, 45, 0, 45, 0])
    np.testing.assert_allclose(shape_joints("i_shape"), 0.0)
    sch = Schedule.from_mapping({"pattern": "moving_head"})
    d = math.radians(45)
    expect = {10: (d, 0.0), 60: (0.0, d), 110: (d, 0.0), 160: (0.0, -d), 210: (-d, 0.0), 260: (0.0, d)}
    for t, (q7, q8) in expect.items():
        r = sch.setpoint(t)
        assert (r[12], r[13]) == pytest.approx((q7, q8))
        np.testing.assert_allclose(r[6:12], [d, 0, d, 0, d, 0])
    assert sch.next_change(10.0) == 50.0 and sch.next_change(50.0) == 100.0


def test_circle_pattern_is_continuous_and_circular():
    sch = Schedule.from_mapping(
        {
            "shape_angle_deg": 55,
            "pattern": "circle",
            "pattern_start_s": 20,
            "pattern_period_s": 40,
            "pattern_amplitude_deg": 20,
        }
    )
    ref = Reference(sch)
    before, after = ref.update(20.0), ref.update(20.0 + 1e-6)
    for a, b in ((before.q, after.q), (before.qdot, after.qdot), (before.qddot, after.qddot)):
        np.testing.assert_allclose(a, b, atol=1e-5)
    A = math.radians(20)
    for t in (60.0, 71.0, 95.5):
        s = ref.update(t)
        dq = s.q[6:8] - np.array([math.radians(55), 0.0])
        assert np.hypot(*dq) == pytest.approx(A, rel=1e-12)
    h = 1e-5
    r2 = Reference(sch)
    q0, q1 = r2.update(30.0).q, r2.update(30.0 + h).q
    np.testing.assert_allclose(r2.update(30.0 + h).qdot, (q1 - q0) / h, atol=1e-5)


def test_from_mapping_units_and_errors():
    sch = Schedule.from_mapping(
        {
            "times_s": [0, 100],
            "x_m": [0, 1.5],
            "z_m": -0.7,
            "pitch_deg": [0, 10],
            "q_deg": [10, 0, 10, 0, 10, 0, 10, 0],
        }
    )
    np.testing.assert_allclose(sch.values[1, :6], [1.5, 0, -0.7, 0, math.radians(10), 0])
    np.testing.assert_allclose(sch.values[:, 6], math.radians(10))
    with pytest.raises(ConfigError, match="reference.yaw_dg"):
        Schedule.from_mapping({"yaw_dg": 3.0})
    with pytest.raises(ConfigError, match="reference.x_m"):
        Schedule.from_mapping({"times_s": [0, 1, 2], "x_m": [0, 1]})
    with pytest.raises(ConfigError, match="reference.q_deg"):
        Schedule.from_mapping({"q_deg": [1, 2, 3]})
    with pytest.raises(ConfigError, match="reference.omega_rad_s"):
        Schedule.from_mapping({"omega_rad_s": float("nan")})
    with pytest.raises(ConfigError, match="reference"):
        Schedule.from_mapping({"times_s": [0, 5, 5]})
    with pytest.raises(ConfigError, match="reference.shape"):
        Schedule.from_mapping({"shape": "s_shape"})
    with pytest.raises(ValueError, match="not before"):
        r = Reference(sch)
        r.update(5.0)
        r.update(4.0)


def test_expm_batch_matches_scipy():
    from scipy.linalg import expm

    from controller.references import expm_batch

    A = np.random.default_rng(3).normal(size=(5, 4, 4)) * 2.0
    E = expm_batch(A)
    for i in range(5):
        np.testing.assert_allclose(E[i], expm(A[i]), rtol=1e-11, atol=1e-12)
