"""controller.laws: the thesis's claims on the scalar-per-coordinate sliding dynamics, and on stand-in models.

The perturbed sliding dynamics of Section 6.1, (6.1): sigma_dot = gamma(sigma, t) u + phi(sigma, t), with
gamma in [0.5, 2] and phi = a vanishing part (0.3 sigma cos t) + a non-vanishing part whose derivative is
bounded (0.5 sin(0.7 t) + 0.2); neither is known to the laws. Each of the 14 coordinates has its own phase.
"""

import numpy as np
import pytest

from bus.config import ConfigError
from controller import hosmo, laws
from controller.laws import LawOutput, TrackingError

N = 14
IDX = np.arange(N)


def gamma(t):
    return 1.25 + 0.75 * np.sin(1.3 * t + IDX)


def phi(s, t):
    return 0.3 * s * np.cos(t + IDX) + 0.5 * np.sin(0.7 * t + IDX) + 0.2


def run(law, T=8.0, dt=1e-3, sub=2):
    """The law at dt, the plant (6.1) by RK4 with u held over the tick."""
    s = np.linspace(-1.0, 1.0, N)
    zr = np.zeros(N)
    steps = int(round(T / dt))
    ts, S, K1 = np.empty(steps), np.empty((steps, N)), []
    h = dt / sub
    for k in range(steps):
        t = k * dt
        out = law.update(t, dt, TrackingError(np.zeros(N), s.copy(), zeta_r=zr))
        ts[k], S[k] = t, s
        K1.append(out.k1.copy())
        u = out.tau
        for j in range(sub):
            tt = t + j * h
            k1 = gamma(tt) * u + phi(s, tt)
            k2 = gamma(tt + h / 2) * u + phi(s + h / 2 * k1, tt + h / 2)
            k3 = gamma(tt + h / 2) * u + phi(s + h / 2 * k2, tt + h / 2)
            k4 = gamma(tt + h) * u + phi(s + h * k3, tt + h)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ts, np.abs(S), np.array(K1)


ADAPTIVE = {"eps": 0.5, "lam": 1.0, "gamma1": 1.0, "omega1": 10.0, "alpha_m": 0.01, "surface": "srmtp"}


@pytest.mark.parametrize(
    "name, params",
    [
        ("sta_adaptive", ADAPTIVE),
        ("gsta", {"k1": 3.0, "k2": 5.0, "beta": 1.0, "surface": "srmtp"}),
        ("gsta_adaptive", {**ADAPTIVE, "beta": 1.0}),
    ],
)
def test_second_order_laws_reach_and_keep_the_surface(name, params):
    ts, S, K1 = run(laws.make(name, params))
    assert S[0].max() == pytest.approx(1.0)
    # finite-time reaching: |sigma| < 1e-3 in every coordinate from 1.5 s on, and it stays there
    assert S[ts >= 1.5].max() < 1e-3
    # and it is not merely slow convergence: after 1.5 s the bound holds to the end of the run
    assert S[ts >= 6.0].max() < 1e-3
    if K1.shape[1]:
        k_half, k_end = K1[ts.searchsorted(4.0)], K1[-1]
        rate = 10.0 * np.sqrt(0.5)
        assert np.all(k_end > 0.5)  # the gains rose from 0 ...
        assert np.all(k_end < rate * 1.5)  # ... for less than 1.5 s of adaptation ...
        np.testing.assert_array_equal(k_half, k_end)  # ... and then stopped (Section 6.1, Fig. 6.4)


def test_without_the_boundary_the_adaptive_gain_never_stops():
    """(3.28)/(6.51): alpha_m exists because numerically sigma is never exactly 0."""
    law = laws.make("gsta_adaptive", {**ADAPTIVE, "beta": 1.0, "alpha_m": 0.0})
    ts, S, K1 = run(law, T=3.0)
    np.testing.assert_allclose(K1[-1], 10.0 * np.sqrt(0.5) * ts[-1], rtol=1e-9)


def test_first_order_smc_keeps_sigma_in_its_boundary_layer():
    """(7.20) with sat(sigma/phi) (Remark 7.5): K gamma_min > |phi| bound, so sigma stays in the layer."""
    layer = 0.05
    law = laws.make("smc", {"K": 3.0, "Kd": 1.0, "boundary": layer, "gravity_compensation": False})
    ts, S, _ = run(law)
    assert S[0].max() > 10 * layer
    assert S[ts >= 1.0].max() <= layer
    assert S[ts >= 1.0].max() > 0.1 * layer  # the layer, not exact sliding: ultimate boundedness


def test_smc_boundary_zero_is_the_sign_function():
    law = laws.make("smc", {"K": 2.0, "Kd": 0.0, "boundary": 0.0, "gravity_compensation": False}, n=3)
    out = law.update(0.0, 0.01, TrackingError(np.zeros(3), np.array([1e-9, -1e-9, 0.5]), zeta_r=np.zeros(3)))
    np.testing.assert_allclose(out.tau, [-2.0, 2.0, -2.0])


def test_sta_output_and_adaptation_are_the_equations():
    """One tick of (3.1), (3.3), (3.28) by hand."""
    law = laws.make(
        "sta_adaptive",
        {
            "eps": 0.1,
            "lam": 2.0,
            "gamma1": 2.0,
            "omega1": 3.0,
            "alpha_m": 0.1,
            "alpha0": 4.0,
            "surface": "srmtp",
        },
        n=2,
    )
    sig = np.array([0.25, -0.05])
    out = law.update(0.0, 0.01, TrackingError(np.zeros(2), sig, zeta_r=np.zeros(2)))
    np.testing.assert_allclose(out.tau, -4.0 * np.sqrt(np.abs(sig)) * np.sign(sig))
    np.testing.assert_allclose(out.k2, 2 * 0.1 * 4.0 + 2.0 + 4 * 0.01)
    out = law.update(0.01, 0.01, TrackingError(np.zeros(2), sig, zeta_r=np.zeros(2)))
    np.testing.assert_allclose(out.k1, [4.0 + 0.01 * 3.0, 4.0])  # only |sigma| > alpha_m adapts
    np.testing.assert_allclose(
        out.tau, -out.k1 * np.sqrt(np.abs(sig)) * np.sign(sig) + 0.01 * 2.84 * np.array([-1.0, 1.0])
    )


# --------------------------------------------------------------------------- model-based laws, stand-in model


class StandIn:
    """A known 14-DOF model: M(x) = M0 + diag(0.2 sin^2 q), h = D zeta + |zeta| zeta + g(x)."""

    def __init__(self, seed=0):
        rng = np.random.default_rng(seed)
        A = rng.normal(size=(N, N))
        self.M0 = A @ A.T / N + 2.0 * np.eye(N)
        self.D = np.diag(rng.uniform(0.5, 2.0, N))
        self.g0 = rng.normal(size=N)

    def mass_matrix(self, x):
        return self.M0 + np.diag(0.2 * np.sin(np.r_[x[:6], x[7:]]) ** 2)

    def bias(self, x, zeta):
        return self.D @ zeta + np.abs(zeta) * zeta + self.restoring(x)

    def restoring(self, x):
        return self.g0 * np.cos(x[7:].sum())

    def acc(self, x, zeta, tau):
        return np.linalg.solve(self.mass_matrix(x), tau - self.bias(x, zeta))


def close_loop(law, model, zeta_r_fn, T=2.0, dt=1e-3, give_rate=True):
    """Euclidean stand-in: x = [pos(3), 0 0 0 1, q(8)] drifts with zeta; plant by semi-implicit Euler/10."""
    x = np.r_[0.1, -0.2, 0.3, 0.0, 0.0, 0.0, 1.0, np.linspace(-0.5, 0.5, 8)]
    zeta = np.linspace(0.3, -0.3, N)
    out_s = []
    for k in range(int(round(T / dt))):
        t = k * dt
        zr, zr_dot = zeta_r_fn(t)
        err = TrackingError(
            np.zeros(N), zeta.copy(), zeta_r=zr, zeta_r_dot=zr_dot if give_rate else None, x=x.copy()
        )
        out = law.update(t, dt, err)
        out_s.append(out.sigma)
        for _ in range(10):
            zeta = zeta + dt / 10 * model.acc(x, zeta, out.tau)
            x[7:] += dt / 10 * zeta[6:]
            x[:3] += dt / 10 * zeta[:3]
    return np.array(out_s)


def test_feedback_linearisation_gives_exponential_sigma_on_the_nominal_model():
    """(7.31) on its own model: sigma_dot = -k_p sigma, so sigma(t) = sigma(0) exp(-k_p t)."""
    model = StandIn()
    law = laws.make("fl", {"kp": 3.0}, model=model)
    S = close_loop(law, model, lambda t: (0.2 * np.sin(t + IDX), 0.2 * np.cos(t + IDX)))
    k = int(1.0 / 1e-3)
    np.testing.assert_allclose(S[k], S[0] * np.exp(-3.0), atol=2e-3 * np.abs(S[0]).max())


def test_feedback_linearisation_differentiates_zeta_r_when_no_rate_is_given():
    model = StandIn(1)
    law = laws.make("fl", "section_7_4_2_fl", model=model)  # k_p = 10
    S = close_loop(law, model, lambda t: (0.2 * np.sin(t + IDX), None), give_rate=False)
    assert np.abs(S[1000:]).max() < 1e-3 * np.abs(S[0]).max() + 1e-6


def test_smc_compensates_the_restoring_forces_of_the_model():
    """(7.20): with g_hat = g and zeta_r = 0 the equilibrium is sigma = 0 for any gains."""
    model = StandIn(2)
    law = laws.make("smc", {"K": 5.0, "Kd": 5.0, "boundary": 0.05}, model=model)
    S = close_loop(law, model, lambda t: (np.zeros(N), np.zeros(N)), T=3.0)
    assert np.abs(S[-1]).max() < 1e-4
    plain = laws.make("smc", {"K": 5.0, "Kd": 5.0, "boundary": 0.05, "gravity_compensation": False}, n=N)
    S2 = close_loop(plain, model, lambda t: (np.zeros(N), np.zeros(N)), T=3.0)
    assert np.abs(S2[-1]).max() > 10 * np.abs(S[-1]).max()  # without g_hat a residual offset in the layer


def test_pid_7_30_and_5_1_are_the_equations():
    law = laws.make("pid", {"kp": 2.0, "kd": 3.0, "ki": 4.0, "surface": "srmtp"})
    zr0, zr1 = np.zeros(N), np.full(N, 0.01)
    z = np.full(N, 0.5)
    law.update(0.0, 0.1, TrackingError(np.zeros(N), z, zeta_r=zr0))
    out = law.update(0.1, 0.1, TrackingError(np.zeros(N), z, zeta_r=zr1))
    np.testing.assert_allclose(out.tau, -2.0 * 0.49 + 3.0 * 0.1 - 4.0 * 0.1 * 0.5)
    law = laws.make("pid", {"kp": 2.0, "kd": 3.0, "ki": 4.0, "body_frame_position": False})
    xi = np.arange(N) * 0.1
    out = law.update(0.0, 0.1, TrackingError(xi, z, zeta_d=np.full(N, 0.25)))
    np.testing.assert_allclose(out.tau, -2.0 * xi - 3.0 * 0.25)
    out = law.update(0.1, 0.1, TrackingError(xi, z, zeta_d=np.full(N, 0.25)))
    np.testing.assert_allclose(out.tau, -2.0 * xi - 3.0 * 0.25 - 4.0 * 0.1 * xi)


def test_gsta_with_hosmo_tracks_without_velocity_measurements():
    """(4.35)-(4.37) with the HOSMO (4.30)-(4.31) on a Euclidean stand-in (J_e = I): x1_dot = x2,
    x2_dot = M^-1 (tau - h). Only x1 is measured; x1 follows x1_d = 0.3 sin(0.5 t + i)."""
    model = StandIn(3)
    M = model.M0
    law = laws.make("gsta", {"k1": 2.0, "k2": 1.0, "beta": 1.0, "surface": "hosmo"}, model=model)
    obs = hosmo.Hosmo(hosmo.HosmoParams(L=5.0, wrap_orientation=False), N)
    dt, I = 1e-3, np.eye(N)
    x1 = np.full(N, 0.1)
    x2 = np.zeros(N)
    obs.reset(x1)
    cfg = np.r_[np.zeros(3), 0, 0, 0, 1, np.zeros(8)]
    errs = []
    for k in range(9000):
        t = k * dt
        xd = 0.3 * np.sin(0.5 * t + IDX)
        xd1, xd2 = 0.15 * np.cos(0.5 * t + IDX), -0.075 * np.sin(0.5 * t + IDX)
        obs.correct(x1)
        terms = obs.terms(xd, xd1, xd2, I)
        out = law.update(t, dt, TrackingError(x1 - xd, x2, x=cfg, hosmo=terms))
        obs.predict(dt, np.linalg.solve(M, out.tau))
        errs.append(np.abs(x1 - xd).max())
        a = np.linalg.solve(M, out.tau - model.D @ x2 - model.g0)
        x1, x2 = x1 + dt * x2 + 0.5 * dt * dt * a, x2 + dt * a
    errs = np.array(errs)
    assert errs[0] > 0.1
    assert errs[7000:].max() < 1e-3


# ------------------------------------------------------------------------------------------- the interface


def test_make_accepts_keys_presets_dataclasses_and_mappings():
    from controller import presets

    a = laws.make("gsta_adaptive", "table_6_1")
    b = laws.make("gsta_adaptive", presets.get("table_6_1"))
    c = laws.make("gsta_adaptive", presets.get("table_6_1").params)
    assert a.params == b.params == c.params
    d = laws.make("pid", {"kp": [1.0] * 14, "kd": 2.0, "ki": 0.0})
    assert d.gain_p.shape == (14,)
    for law in (a, d):
        out = law.update(0.0, 0.01, TrackingError(np.zeros(14), np.zeros(14), zeta_r=np.zeros(14)))
        assert isinstance(out, LawOutput) and out.tau.shape == (14,) and out.sigma.shape == (14,)
    assert a.update(0.0, 0.01, TrackingError(np.zeros(14), np.zeros(14))).k1.shape == (14,)
    assert d.update(0.0, 0.01, TrackingError(np.zeros(14), np.zeros(14))).k1.shape == (0,)


def test_reset_restores_the_initial_state():
    law = laws.make("gsta_adaptive", "table_7_2")
    err = TrackingError(np.zeros(14), np.ones(14), zeta_r=np.zeros(14))
    first = law.update(0.0, 0.01, err)
    for k in range(50):
        law.update(0.01 * k, 0.01, err)
    law.reset()
    again = law.update(0.0, 0.01, err)
    np.testing.assert_array_equal(first.tau, again.tau)
    np.testing.assert_array_equal(first.k1, again.k1)


def test_bad_input_is_refused_by_name():
    law = laws.make("gsta", "table_7_4")
    ok = TrackingError(np.zeros(14), np.zeros(14), zeta_r=np.zeros(14))
    with pytest.raises(ValueError, match="dt"):
        law.update(0.0, 0.0, ok)
    with pytest.raises(ValueError, match="NaN"):
        law.update(0.0, 0.01, ok._replace(zeta=np.full(14, np.nan)))
    with pytest.raises(ValueError, match="must both be"):
        law.update(0.0, 0.01, ok._replace(zeta=np.zeros(13)))
    with pytest.raises(ValueError, match="zeta_r"):
        law.update(0.0, 0.01, ok._replace(zeta_r=None))
    with pytest.raises(ValueError, match="unknown name"):
        laws.make("lqr", {})
    with pytest.raises(ConfigError, match="controller.law.k3"):
        laws.make("gsta", {"k3": 1.0})
    with pytest.raises(ValueError, match="is for law 'gsta'"):
        laws.make("pid", "table_7_4")
    with pytest.raises(ValueError, match="k1: expected a scalar or 14"):
        laws.make("gsta", {"k1": [1.0, 2.0]})
    with pytest.raises(ValueError, match="k2: must be > 0"):
        laws.make("gsta", {"k2": -1.0})
    with pytest.raises(ValueError, match="needs the nominal model"):
        laws.make("fl", {"kp": 1.0})
    with pytest.raises(ValueError, match="needs the nominal model"):
        laws.make("gsta", "table_4_1_c_shape_hosmo")
    with pytest.raises(ValueError, match="surface"):
        laws.make("smc", {"surface": "quaternion"})


def test_feedback_linearisation_on_the_vehicle_model():
    """(7.31) through VehicleModel on the real nominal model: the model's own forward dynamics under the FL
    input give zeta_dot = zeta_r_dot - k_p sigma exactly, and g_hat is the bias at rest."""
    vehicle = pytest.importorskip("vehicle")
    model = vehicle.build(vehicle.eelume_2020(base_link=5), vehicle.Hydro())
    data = vehicle.Data(model)
    q = np.radians([55, 0, 55, 0, 55, 0, 55, 0])
    x = vehicle.configuration((0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 1.0), q)
    rng = np.random.default_rng(4)
    zeta, zr, zr_dot = rng.normal(0, 0.1, N), rng.normal(0, 0.1, N), rng.normal(0, 0.1, N)
    law = laws.make("fl", {"kp": 2.0}, model=(model, data))
    out = law.update(0.0, 0.01, TrackingError(np.zeros(N), zeta, zeta_r=zr, zeta_r_dot=zr_dot, x=x))
    acc = vehicle.forward_dynamics(model, vehicle.Data(model), x, zeta, out.tau)
    np.testing.assert_allclose(acc, zr_dot - 2.0 * (zeta - zr), atol=1e-8)
    vm = laws.VehicleModel(model, data)
    np.testing.assert_allclose(vm.restoring(x), vehicle.bias(model, data, x, np.zeros(N)), atol=1e-12)


def test_pid_5_1_acts_on_the_euler_angle_error_2_12():
    """(5.1)/(5.4): xi_tilde_e = [eta1 - eta1_d, eta2 - eta2_d, q - q_d] (2.12), the Euler-angle error, not
    the quaternion error eps_tilde of (2.9) (about half the angle). A 40 deg yaw, 10 deg pitch, -15 deg roll
    error from the same tracking_error the controller builds: tau's moment is -k_p times the angles (rad)."""
    import math

    from controller import surfaces

    ang, ang_d = np.radians([5.0, 10.0, 170.0]), np.radians([20.0, 0.0, -150.0])  # yaw error wraps to -40
    x = np.r_[0.1, 0.0, 0.0, surfaces.quaternion_from_euler(ang), np.zeros(8)]
    err = surfaces.tracking_error(
        x, np.zeros(N), np.zeros(3), surfaces.quaternion_from_euler(ang_d), np.zeros(8)
    )
    law = laws.make("pid", {"kp": 2.0, "kd": 0.0, "ki": 0.0, "body_frame_position": False})
    out = law.update(0.0, 0.01, err)
    want = np.radians([-15.0, 10.0, -40.0])
    np.testing.assert_allclose(out.sigma[3:6], want, atol=1e-12)
    np.testing.assert_allclose(out.tau[3:6], -2.0 * want, atol=1e-12)
    assert abs(err.xi_tilde[5]) < 0.6 * math.radians(40.0)  # the quaternion error the SMC surfaces use: ~half
    np.testing.assert_allclose(out.tau[0], -0.2)
    same = surfaces.tracking_error_euler(x, np.zeros(N), np.zeros(3), ang_d, np.zeros(8))
    np.testing.assert_allclose(same.xi_tilde[3:6], want, atol=1e-12)
    np.testing.assert_allclose(law.update(0.01, 0.01, same).tau[3:6], -2.0 * want - 0.0, atol=1e-12)
