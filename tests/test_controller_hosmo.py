"""controller.hosmo: the HOSMO (3.10)-(3.11) recovers derivatives of known smooth signals, to a stated
accuracy after a stated time, and more accurately with a smaller step."""

import math

import numpy as np
import pytest

from controller import hosmo
from controller.hosmo import Hosmo, HosmoParams

N = 14
PH = np.linspace(0.0, 2.0, N)


def signal(t, w):
    """f = sin(w t + ph) + 0.5 sin(2.3 w t); |f'''| <= w^3 (1 + 0.5 * 2.3^3) = 7.08 w^3."""
    f = np.sin(w * t + PH) + 0.5 * np.sin(2.3 * w * t)
    df = w * np.cos(w * t + PH) + 1.15 * w * np.cos(2.3 * w * t)
    ddf = -(w**2) * np.sin(w * t + PH) - 0.5 * (2.3 * w) ** 2 * np.sin(2.3 * w * t)
    return f, df, ddf


def run(L, w, dt, T):
    obs = Hosmo(HosmoParams(L=L, wrap_orientation=False), N)
    obs.reset(signal(0.0, w)[0] + 0.05)  # a 5 cm / 0.05 rad initial error, zero velocity estimate
    ts, e1, e2, e3 = [], [], [], []
    for k in range(int(round(T / dt))):
        t = k * dt
        obs.correct(signal(t, w)[0])
        f, df, ddf = signal(t, w)
        ts.append(t)
        e1.append(np.abs(obs.x1 - f).max())
        e2.append(np.abs(obs.x2 - df).max())
        e3.append(np.abs(obs.x3 - ddf).max())
        obs.predict(dt)
    return np.array(ts), np.array(e1), np.array(e2), np.array(e3)


def test_recovers_the_derivative_with_L_above_the_third_derivative_bound():
    """L = 10 >= |f'''| = 7.1, 1 kHz: |x2_hat - f'| < 5e-3 (0.2 % of the 2.2 amplitude) from 1 s on."""
    ts, e1, e2, e3 = run(10.0, 1.0, 1e-3, 6.0)
    assert e2[0] > 1.0
    assert e2[ts >= 1.0].max() < 5e-3
    assert e1[ts >= 1.0].max() < 1e-5
    assert e3[ts >= 1.0].max() < 0.5  # f'' (amplitude 3.6) too, coarser: x3 chatters by k3 dt per tick


def test_accuracy_improves_with_a_smaller_step():
    ts1, _, e2a, _ = run(10.0, 1.0, 1e-3, 4.0)
    ts2, _, e2b, _ = run(10.0, 1.0, 2.5e-4, 4.0)
    a, b = e2a[ts1 >= 2.0].max(), e2b[ts2 >= 2.0].max()
    assert b < a / 2.5  # about linear in the step


def test_thesis_gain_at_the_control_rate():
    """L = 0.1 (Tables 3.1, 4.1) at 100 Hz on a slow motion (w = 0.3 rad/s, |f'''| = 0.19): the velocity
    error is below 5e-3 from 3 s on."""
    ts, _, e2, _ = run(0.1, 0.3, 0.01, 20.0)
    assert e2[ts >= 3.0].max() < 5e-3


def test_known_input_is_not_estimated_twice():
    """A double integrator driven by a known b = sin t: with b fed to (3.10), x3_hat stays near 0."""
    obs = Hosmo(HosmoParams(L=1.0, wrap_orientation=False), 1)
    dt = 1e-3
    x, v = 0.0, 1.0
    obs.reset(np.array([x]))
    for k in range(8000):
        b = np.array([math.sin(k * dt)])
        obs.correct(np.array([x]))
        obs.predict(dt, b)
        x, v = x + dt * v + 0.5 * dt * dt * b[0], v + dt * b[0]
    assert abs(obs.x2[0] - v) < 1e-3 and abs(obs.x3[0]) < 2e-2


def test_recursive_form_equals_the_thesis_form_with_k2_sqrt_k1():
    """z2 = k2 |z1|^(1/2) sgn = k2 sqrt(k1) |e1|^(1/3) sgn (3.11); z3 = k3 sgn(e1)."""
    obs = Hosmo(HosmoParams(L=[0.5, 2.0, 8.0], wrap_orientation=False), 3)
    obs.reset(np.zeros(3))
    e = np.array([0.2, -0.01, 3.0])
    st = obs.correct(e)
    k1, k2, k3 = hosmo.gains(np.array([0.5, 2.0, 8.0]))
    np.testing.assert_allclose(k1, 6 * np.cbrt([0.5, 2.0, 8.0]))
    np.testing.assert_allclose(st.z1, k1 * np.abs(e) ** (2 / 3) * np.sign(e))
    np.testing.assert_allclose(st.z2, k2 * np.sqrt(k1) * np.abs(e) ** (1 / 3) * np.sign(e))
    np.testing.assert_allclose(st.z3, k3 * np.sign(e))


def test_orientation_error_is_wrapped():
    obs = Hosmo(HosmoParams(L=1.0), N)
    y = np.zeros(N)
    y[5] = math.pi - 0.01
    obs.reset(y)
    y2 = y.copy()
    y2[5] = -math.pi + 0.01  # +0.02 rad through +-pi
    st = obs.correct(y2)
    assert st.z1[5] == pytest.approx(6.0 * 0.02 ** (2 / 3), rel=1e-6)


def test_helpers_and_bad_input():
    from controller import surfaces as sf

    x = np.r_[1.0, 2.0, 3.0, sf.quaternion_from_euler([0.1, -0.2, 0.3]), np.arange(8) * 0.1]
    np.testing.assert_allclose(hosmo.measurement(x), np.r_[1, 2, 3, 0.1, -0.2, 0.3, np.arange(8) * 0.1])
    je, jinv = sf.je_matrix(np.array([0.1, -0.2, 0.3])), sf.je_inverse(np.array([0.1, -0.2, 0.3]))
    M = np.diag(np.arange(1.0, 15.0))
    tau = np.ones(14)
    np.testing.assert_allclose(hosmo.input_acceleration(je, M, tau), je @ (tau / np.arange(1.0, 15.0)))
    np.testing.assert_allclose(hosmo.zeta_estimate(jinv, je @ tau), tau)
    obs = Hosmo(HosmoParams(L=1.0), N)
    with pytest.raises(ValueError, match="y"):
        obs.correct(np.full(N, np.nan))
    with pytest.raises(ValueError, match="dt"):
        obs.predict(-1.0)
    with pytest.raises(ValueError, match="hosmo.L"):
        Hosmo(HosmoParams(L=-1.0), N)
