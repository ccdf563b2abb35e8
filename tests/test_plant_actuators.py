"""plant_emulator.actuators: thruster map and lag, joint limits, dead zone, delay, 2016 servo (issue 2)."""

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit

from plant_emulator.actuators import (
    JointParams,
    JointTorqueActuator,
    ServoParams,
    ThrusterBank,
    ThrusterParams,
    joint_servo_torque,
    thrust_map,
)


def steady_thrust(params, commands, settle_s=3.0, dt=0.01):
    """Thrust a bank reaches after holding each command for many time constants (the map as an experiment)."""
    bank = ThrusterBank(params, len(commands))
    for _ in range(int(settle_s / dt)):
        f = bank.step(commands, dt)
    return f


def test_profiles_and_flag():
    assert ThrusterParams.ideal().ideal is True and ThrusterParams.lab().ideal is False
    assert ThrusterParams().ideal is False
    assert ThrusterParams.lab(max_thrust_n=50.0).max_thrust_n == 50.0
    assert ThrusterParams.lab().current(100.0) == pytest.approx(23.0)  # ±100 ↔ ±23 A (thesis 2.4.2)
    assert ThrusterParams.lab().current(-250.0) == pytest.approx(-23.0)


def test_ideal_thruster_is_linear_and_instantaneous():
    p = ThrusterParams.ideal()
    u = np.array([-100.0, -37.0, 0.0, 12.5, 100.0])
    bank = ThrusterBank(p, len(u))
    f = bank.step(u, 0.01)  # one step, no lag
    np.testing.assert_allclose(f, u / 100.0 * 60.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(thrust_map(u, ThrusterParams.ideal(max_thrust_n=50.0)), u / 2.0, atol=1e-12)


def test_lab_steady_thrust_follows_the_configured_map():
    p = ThrusterParams.lab(dead_zone_command=5.0, reverse_ratio=0.7, saturation_gain=1.5)
    u = np.linspace(-100.0, 100.0, 81)
    f = steady_thrust(p, u)
    # what the bank settles to is the map (3 s = 30 time constants: e^-30 of the initial error)
    np.testing.assert_allclose(f, thrust_map(u, p), atol=1e-9)
    # ... and the map has the properties it is configured with:
    inside = np.abs(u) <= 5.0
    assert np.all(f[inside] == 0.0)  # dead zone
    assert f[-1] == pytest.approx(60.0) and f[0] == pytest.approx(-0.7 * 60.0)  # saturation value, reverse
    fwd = u > 5.0
    np.testing.assert_allclose(-thrust_map(-u[fwd], p), 0.7 * f[fwd], rtol=1e-12)  # reverse ratio everywhere
    assert np.all(np.diff(f) >= 0.0)  # monotone
    slope = np.diff(f[fwd]) / np.diff(u[fwd])
    assert slope[-1] < 0.5 * slope[0]  # flattens toward the saturation near 60 N
    # the driver's linear assumption is wrong in the middle: the true map gives more than u/100·F at 50 %
    assert thrust_map(50.0, p) > 30.0 + 3.0


def test_lag_time_constant_is_recovered_within_5_percent():
    for tau in (0.05, 0.1, 0.3):
        p = ThrusterParams.lab(tau_s=tau)
        bank = ThrusterBank(p, 1)
        dt = 0.004
        t = np.arange(1, int(5 * tau / dt) + 1) * dt
        y = np.array([bank.step([80.0], dt)[0] for _ in t])
        model = lambda t, f_ss, T: f_ss * (1.0 - np.exp(-t / T))  # noqa: E731
        (f_ss, T), _ = curve_fit(model, t, y, p0=(50.0, 1.0))
        assert abs(T - tau) / tau < 0.05, (T, tau)
        assert f_ss == pytest.approx(float(thrust_map(80.0, p)), rel=0.01)
        # 63.2 % rise time read off the response, as a lab test would
        t63 = float(np.interp(1.0 - math.exp(-1.0), y / f_ss, t))
        assert abs(t63 - tau) / tau < 0.05


def test_lag_discretization_is_step_size_independent():
    p = ThrusterParams.lab()
    coarse, fine = ThrusterBank(p, 2), ThrusterBank(p, 2)
    u = np.array([60.0, -90.0])
    for _ in range(10):
        a = coarse.step(u, 0.02)
    for _ in range(200):
        b = fine.step(u, 0.001)
    np.testing.assert_allclose(a, b, rtol=1e-10)


def test_command_limits_hold():
    p = ThrusterParams.lab()
    f = steady_thrust(p, np.array([1000.0, -1000.0, 100.0, -100.0]))
    assert f[0] == pytest.approx(f[2]) and f[1] == pytest.approx(f[3])
    assert np.all(np.abs(f) <= 60.0 + 1e-12)


@pytest.mark.parametrize(
    "command, word",
    [([np.nan, 0.0], "non-finite"), ([0.0, 0.0, 0.0], "shape"), ([[0.0, 0.0]], "shape")],
)
def test_bad_thruster_input_raises(command, word):
    bank = ThrusterBank(ThrusterParams.lab(), 2)
    with pytest.raises(ValueError, match=word):
        bank.step(command, 0.01)
    with pytest.raises(ValueError, match="dt"):
        bank.step([0.0, 0.0], float("nan"))
    with pytest.raises(ValueError, match="tau_s"):
        ThrusterParams(tau_s=-1.0)
    with pytest.raises(ValueError, match="reverse_ratio"):
        ThrusterParams(reverse_ratio=float("nan"))


def test_joint_torque_limit_and_dead_zone():
    act = JointTorqueActuator(JointParams(torque_limit_nm=16.0, dead_zone_nm=0.5), 4)
    out = act.step([40.0, -17.0, 0.4, -3.0], 0.01)
    np.testing.assert_allclose(out, [16.0, -16.0, 0.0, -2.5])
    act = JointTorqueActuator(JointParams.ideal(), 2)
    np.testing.assert_allclose(act.step([15.9, -100.0], 0.01), [15.9, -16.0])
    with pytest.raises(ValueError, match="joint torque"):
        act.step([np.inf, 0.0], 0.01)


def test_joint_delay_is_a_pure_delay():
    dt, delay = 0.01, 0.05
    act = JointTorqueActuator(JointParams(delay_s=delay), 1)
    cmd = np.sin(np.arange(200) * 0.1) * 10.0
    out = np.array([act.step([c], dt)[0] for c in cmd])
    k = round(delay / dt)
    assert np.all(out[:k] == 0.0)
    np.testing.assert_allclose(out[k:], cmd[:-k], atol=1e-12)
    act.reset()
    assert act.step([5.0], dt)[0] == 0.0


def test_joint_delay_not_a_multiple_of_the_step_holds_the_older_command():
    act = JointTorqueActuator(JointParams(delay_s=0.025), 1)
    out = [act.step([float(i + 1)], 0.01)[0] for i in range(6)]
    # command i issued at t=0.01 i reaches the joint at 0.01 i + 0.025: seen from the next step boundary
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]


def test_servo_torque_is_p_controller_and_limited():
    p = ServoParams(kp=40.0, kd=8.0, torque_limit_nm=16.0)
    tau = joint_servo_torque([0.1, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], p)
    np.testing.assert_allclose(tau, [4.0, 16.0, -8.0])
    with pytest.raises(ValueError, match="joint reference"):
        joint_servo_torque([np.nan], [0.0], [0.0], p)
    with pytest.raises(ValueError, match="joint rate"):
        joint_servo_torque([0.0, 0.0], [0.0, 0.0], [0.0], p)


def test_servo_closes_the_loop_on_a_joint():
    """A 1-DOF joint I q̈ = τ under the servo settles at the reference (no steady error: no load)."""
    p = ServoParams()
    inertia, q, qd, dt = 0.5, 0.0, 0.0, 1e-3
    for _ in range(10000):
        tau = joint_servo_torque([0.5], [q], [qd], p)[0]
        qd += dt * tau / inertia
        q += dt * qd
    assert q == pytest.approx(0.5, abs=1e-4)
