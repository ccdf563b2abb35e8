"""The opt-in upper bound on the adaptive gains: k1_max (adaptive GSTA, (6.51)) and alpha_max (STA, (3.28)).

Open loop (a fixed sequence of sliding variables, so the gains evolve independently of the output): the
bounded gain is exactly min(unbounded gain, bound) at every tick, k2 follows (6.51b), and None or a bound
never reached changes nothing bit for bit. Closed loop: the inspection_2020_lab settings (lab plant:
thruster lag, dead zone) for 90 s with the bound the scenario sets (roll and joints held at their start
gains, 1.5x on the rest): the gains stay under it, the thrusters stay off their limit, the errors stay small.
"""

import numpy as np
import pytest

from bus.config import ConfigError
from controller import laws
from controller.config import ControllerConfig
from controller.laws import TrackingError
from controller.laws.gsta_adaptive import GstaAdaptiveParams
from controller.laws.sta import StaParams

N = 14
START = (20.0, 20.0, 20.0, 10.0, 20.0, 20.0) + (3.0,) * 8  # the k1_0 of presets table_6_1 / table_6_2
LAB_BOUND = (30.0, 30.0, 30.0, 10.0, 30.0, 30.0) + (3.0,) * 8  # docs/controllers.md item 8, lab toml
OPEN = {"eps": 0.5, "lam": 1.0, "gamma1": 1.0, "omega1": 10.0, "alpha_m": 0.01, "surface": "srmtp"}


def open_loop(law, steps=400, dt=0.01):
    """k1, k2, tau over a fixed sigma sequence (coordinates alternating in and out of the dead band)."""
    t = np.arange(steps)[:, None] * dt
    sig = 0.3 * np.sin(1.7 * t + np.arange(N)) + 0.05 * np.cos(9.0 * t)
    z = np.zeros(N)
    out = [law.update(k * dt, dt, TrackingError(z, s, zeta_r=z)) for k, s in enumerate(sig)]
    return (np.array([o.k1 for o in out]), np.array([o.k2 for o in out]), np.array([o.tau for o in out]))


@pytest.mark.parametrize(
    "name, field, start_field, extra",
    [
        ("gsta_adaptive", "k1_max", "k1_0", {"beta": 1.0}),
        ("sta_adaptive", "alpha_max", "alpha0", {}),
    ],
)
def test_the_bound_clips_the_gain_and_k2_follows(name, field, start_field, extra):
    base = {**OPEN, **extra, start_field: 1.0}
    free_k1, free_k2, free_tau = open_loop(laws.make(name, base))
    assert free_k1[-1].min() > 10.0  # unbounded: every coordinate's gain climbed well past 10 in 4 s
    bound = np.linspace(2.0, 12.0, N)
    k1, k2, _ = open_loop(laws.make(name, {**base, field: tuple(bound)}))
    np.testing.assert_array_equal(k1, np.minimum(free_k1, bound))
    assert np.all(k1 <= bound) and np.all(k1[-1] == bound)  # reached, and held
    np.testing.assert_allclose(k2, 2 * 0.5 * k1 + 1.0 + 4 * 0.25, rtol=1e-15)  # (6.51b) / (3.3)
    # None and a bound never reached: the printed law, bit for bit
    for same in ({**base, field: None}, {**base, field: 1e9}):
        s_k1, s_k2, s_tau = open_loop(laws.make(name, same))
        np.testing.assert_array_equal(s_k1, free_k1)
        np.testing.assert_array_equal(s_k2, free_k2)
        np.testing.assert_array_equal(s_tau, free_tau)


def test_presets_have_no_bound():
    assert laws.make("gsta_adaptive", "table_6_1").k1_max is None
    assert laws.make("sta_adaptive", "table_6_2").alpha_max is None


@pytest.mark.parametrize(
    "params, message",
    [
        (GstaAdaptiveParams(k1_0=START, k1_max=0.0), "k1_max: must be > 0"),
        (GstaAdaptiveParams(k1_0=1.0, k1_max=-2.0), "k1_max: must be > 0"),
        (GstaAdaptiveParams(k1_0=START, k1_max=(1.0,) * 3), "k1_max: expected a scalar or 14 values"),
        (GstaAdaptiveParams(k1_0=START, k1_max=float("nan")), "k1_max: must be finite"),
        (GstaAdaptiveParams(k1_0=START, k1_max=15.0), r"k1_max: must be >= k1_0 .* at \[0, 1, 2, 4, 5\]"),
        (StaParams(alpha0=START, alpha_max=9.0), r"alpha_max: must be >= alpha0 .* at \[0, 1, 2, 3, 4, 5\]"),
    ],
)
def test_bad_bounds_are_refused_by_name(params, message):
    name = "gsta_adaptive" if isinstance(params, GstaAdaptiveParams) else "sta_adaptive"
    with pytest.raises(ValueError, match=message):
        laws.make(name, params)


def test_the_bound_comes_from_the_scenario_gains_like_k1_0():
    cfg = ControllerConfig.from_mapping(
        {"law": "gsta_adaptive", "preset": "table_6_1", "gains": {"k1_max": list(LAB_BOUND)}}
    )
    law = laws.make(cfg.law, cfg.law_params())
    np.testing.assert_array_equal(law.k1_max, LAB_BOUND)
    np.testing.assert_array_equal(law.k1_0, START)  # the rest of the preset kept
    # a [controller.law]-style mapping with no preset
    assert laws.make("gsta_adaptive", {"k1_0": 2.0, "k1_max": 3.0}).k1_max.tolist() == [3.0] * N
    with pytest.raises(ConfigError, match="controller.gains.k1_maxx"):
        ControllerConfig.from_mapping({"gains": {"k1_maxx": 30.0}}).law_params()
    with pytest.raises(ValueError, match="k1_max: must be >= k1_0"):
        cfg = ControllerConfig.from_mapping({"gains": {"k1_max": 12.0}})
        laws.make(cfg.law, cfg.law_params())


def angle_deg(qa, qb):
    """Angle of the rotation between unit quaternions [x, y, z, w], row by row."""
    return np.degrees(2.0 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=1)), 0.0, 1.0)))


def test_lab_case_with_the_bound_stays_off_the_thruster_limit():
    """90 s of inspection_2020_lab in lockstep on the in-process transport (the rig's nodes: lab plant, lab
    mocap with its 20 ms latency, noise, dropouts and 5 cm outliers, the plant's sensor noise), on the
    Chapter 6 surface (6.43) K_p = K_q = 1 (presets.SURFACE_6_43). The bound holds roll and the joints at
    their start gains; the thrusters stay off their limit but for isolated peaks; the slightly heavy robot
    sinks inside the adaptation's dead band (alpha_m / K_p = 5 cm) before the errors settle. Unbounded, the
    roll gain runs away and the thrusters saturate (not asserted)."""
    from ops import inproc, scenario

    sc = scenario.load("inspection_2020_lab", {"scenario.mode": "lockstep", "scenario.duration_s": 90.0})
    np.testing.assert_array_equal(sc.resolved()["controller"]["gains"]["k1_max"], LAB_BOUND)  # it sets it
    r = inproc.run(sc)
    assert r.outcome.ok, r.outcome
    n = len(r.t)
    assert r.k1.shape == (n, N) and n == 9001
    assert np.all(r.k1 <= np.array(LAB_BOUND))
    held = [3, *range(6, N)]  # roll and joints: bound = start, no adaptation
    np.testing.assert_array_equal(r.k1[:, held], np.broadcast_to(np.array(LAB_BOUND)[held], (n, 9)))
    assert np.any(r.k1[-1, :6] > r.k1[0, :6])  # the base did adapt
    at_limit = np.abs(r.command).max(axis=1) >= 100.0 - 1e-9
    assert at_limit.mean() < 0.005  # 0.1 % measured; unbounded, 43 %
    late = r.t >= 30.0
    later = r.t >= 60.0
    pos_cm = 100.0 * np.linalg.norm(r.position - r.position_d, axis=1)
    att = angle_deg(r.quaternion, r.quaternion_d)
    # measured: 6.0, 1.6, 0.7 cm and 9.3, 3.9, 2.2 deg after 10, 30, 60 s
    assert pos_cm[r.t >= 10.0].max() < 8.0 and pos_cm[late].max() < 2.5 and pos_cm[later].max() < 1.2
    assert att[r.t >= 10.0].max() < 12.0 and att[late].max() < 5.0 and att[later].max() < 3.5
