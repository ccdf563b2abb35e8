"""mocap_bridge.model: noise and latency statistics, seeds, bursty dropouts, outliers, volume/surface loss."""

import math

import numpy as np
import pytest

from mocap_bridge.config import MocapConfig
from mocap_bridge.model import MocapModel, quat_conj, quat_exp, quat_log, quat_multiply, slerp

V = np.array([0.4, -0.1, 0.0])  # m/s, base-link velocity of the analytic truth
P0 = np.array([-2.0, 0.3, -0.8])
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
W = 0.2  # rad/s about a fixed axis: slerp between samples is then exact


def truth(t):
    return P0 + V * t, quat_exp(W * t * AXIS)


def run(cfg, seed, n, links=None):
    """Lockstep-like: truth at each frame instant, then the frame delivered then."""
    model = MocapModel(cfg, seed)
    frames = []
    for k in range(n):
        t = k / cfg.rate_hz
        p, q = truth(t)
        model.add_truth(t, p, q, None if links is None else links(t, p))
        frames.append(model.frame(t))
    return frames


def quiet(**kw):
    # a box large enough that the analytic truth never leaves it (the volume test sets its own)
    base = dict(
        dropout_p_enter=0.0, outlier_p=0.0, volume_size_m=[1e4, 1e4, 10.0], volume_center_m=[0, 0, -5]
    )
    return MocapConfig.from_mapping({**base, **kw})


def test_quaternion_helpers():
    rv = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(quat_log(quat_exp(rv)), rv, atol=1e-14)
    q0, q1 = quat_exp(0.2 * AXIS), quat_exp(1.0 * AXIS)
    np.testing.assert_allclose(slerp(q0, q1, 0.25), quat_exp(0.4 * AXIS), atol=1e-14)
    np.testing.assert_allclose(slerp(q0, -q1, 0.25), quat_exp(0.4 * AXIS), atol=1e-14)  # shorter arc
    np.testing.assert_allclose(quat_multiply(q0, quat_conj(q0)), [0, 0, 0, 1], atol=1e-15)


def test_ideal_profile_is_the_truth_now():
    cfg = MocapConfig.profile("ideal")
    for f in run(cfg, 1, 50):
        p, q = truth(f.t)
        assert f.valid and f.sample_t == f.t
        np.testing.assert_allclose(f.position, p, atol=1e-12)
        np.testing.assert_allclose(f.quaternion, q, atol=1e-12)


def test_noise_and_latency_statistics_match_the_configuration():
    cfg = quiet(latency_s=0.02, jitter_s=0.004, noise_position_m=0.002, noise_orientation_deg=0.5)
    n = 20000
    frames = run(cfg, 7, n)[10:]  # skip the start, where the exposure is held at the first sample
    n = len(frames)
    assert all(f.valid for f in frames)
    age = np.array([f.t - f.sample_t for f in frames])
    dp = np.array([f.position - truth(f.sample_t)[0] for f in frames])
    dth = np.array([quat_log(quat_multiply(quat_conj(truth(f.sample_t)[1]), f.quaternion)) for f in frames])

    # latency: fixed part plus U[0, jitter]; bounds exact, moments within 5 standard errors
    assert age.min() >= 0.02 - 1e-12 and age.max() <= 0.024 + 1e-12
    sd_j = 0.004 / math.sqrt(12.0)
    assert abs(age.mean() - 0.022) < 5 * sd_j / math.sqrt(n)
    assert abs(age.std() - sd_j) < 5 * sd_j / math.sqrt(2 * n) * 1.2  # uniform kurtosis: close to normal's
    # exposures strictly increasing
    assert np.all(np.diff([f.sample_t for f in frames]) > 0)

    # noise: zero mean (the pose belongs to sample_t: a timing error would bias by V·dt), configured std
    for err, sigma in ((dp, 0.002), (dth, math.radians(0.5))):
        se_mean, se_std = sigma / math.sqrt(n), sigma / math.sqrt(2 * n)
        assert np.all(np.abs(err.mean(axis=0)) < 5 * se_mean), err.mean(axis=0)
        assert np.all(np.abs(err.std(axis=0) - sigma) < 5 * se_std), err.std(axis=0)
    # axes independent
    c = np.corrcoef(dp.T)[np.triu_indices(3, 1)]
    assert np.all(np.abs(c) < 5 / math.sqrt(n))


def test_same_seed_same_frames_other_seed_other_frames():
    cfg = MocapConfig.profile("lab", dropout_p_enter=0.05, outlier_p=0.05)
    a, b, c = run(cfg, 42, 300), run(cfg, 42, 300), run(cfg, 43, 300)
    key = lambda fs: [(f.sample_t, f.valid, f.reason, *f.position, *f.quaternion) for f in fs]  # noqa: E731
    assert key(a) == key(b)
    assert key(a) != key(c)
    assert [f.valid for f in a] != [f.valid for f in c]
    # a Generator seed works too and is reproducible
    ga = run(cfg, np.random.default_rng(5), 50)
    gb = run(cfg, np.random.default_rng(5), 50)
    assert key(ga) == key(gb)


def test_effects_have_independent_streams():
    """Switching outliers on does not change the noise of the frames that are not outliers."""
    a = run(quiet(), 3, 500)
    b = run(quiet(outlier_p=0.1), 3, 500)
    same = [(fa, fb) for fa, fb in zip(a, b, strict=True) if not fb.outlier]
    assert 350 < len(same) < 500
    for fa, fb in same:
        np.testing.assert_array_equal(fa.position, fb.position)


def burst_lengths(lost):
    runs, k = [], 0
    for x in lost:
        if x:
            k += 1
        elif k:
            runs.append(k)
            k = 0
    return np.array(runs)


def test_dropouts_are_bursty_gilbert_elliott():
    p_enter, p_exit = 0.02, 0.2
    cfg = quiet(dropout_p_enter=p_enter, dropout_p_exit=p_exit, rate_hz=1000.0, jitter_s=0.0005)
    frames = run(cfg, 11, 50000)
    lost = np.array([not f.valid for f in frames])
    assert {f.reason for f in frames if not f.valid} == {"dropout"}
    runs = burst_lengths(lost)
    mean_len, sd_len = 1 / p_exit, math.sqrt(1 - p_exit) / p_exit  # geometric burst length
    assert abs(runs.mean() - mean_len) < 5 * sd_len / math.sqrt(len(runs)), runs.mean()
    rate = p_enter / (p_enter + p_exit)
    # the loss indicator is autocorrelated: inflate the binomial error by the chain's (1+ρ)/(1−ρ), ρ = 0.78
    rho = 1 - p_enter - p_exit
    se = math.sqrt(rate * (1 - rate) / len(lost) * (1 + rho) / (1 - rho))
    assert abs(lost.mean() - rate) < 5 * se
    # bursty: a lost frame is followed by a lost frame far more often than the marginal loss rate
    p_stay = np.mean(lost[1:][lost[:-1]])
    assert abs(p_stay - (1 - p_exit)) < 0.03 and p_stay > 5 * lost.mean()


def test_outliers_are_rare_and_several_centimetres():
    cfg = quiet(outlier_p=0.01, outlier_m=0.06, noise_position_m=0.0)
    frames = run(cfg, 5, 20000)
    out = [f for f in frames if f.outlier]
    expected = 0.01 * len(frames)
    assert abs(len(out) - expected) < 5 * math.sqrt(expected)
    for f in out:
        assert np.linalg.norm(f.position - truth(f.sample_t)[0]) == pytest.approx(0.06, abs=1e-9)
    for f in frames[:200]:
        if not f.outlier:
            np.testing.assert_allclose(f.position, truth(f.sample_t)[0], atol=1e-12)


def test_volume_loss_happens_exactly_outside_the_box():
    # box x in [-5, 5]; the base moves at +0.4 m/s from x = 3.5: leaves at t = (5 - 3.5)/0.4 = 3.75 s
    global P0
    saved, P0 = P0, np.array([3.5, 0.3, -0.8])
    try:
        cfg = quiet(latency_s=0.05, jitter_s=0.0, noise_position_m=0.0)
        cfg = MocapConfig.from_mapping(
            {**cfg.to_mapping(), "volume_size_m": [10.0, 5.45, 1.35], "volume_center_m": [0.0, 0.0, -0.75]}
        )
        frames = run(cfg, 0, 600)
    finally:
        P0 = saved
    for f in frames:
        x = 3.5 + 0.4 * f.sample_t
        assert f.valid == (x <= 5.0), (f.t, f.sample_t, x, f.reason)
        assert f.reason == ("" if x <= 5.0 else "volume")
    # the exposure, not the delivery, is what is checked: the first lost frame is delivered 50 ms late
    first = next(f for f in frames if not f.valid)
    assert first.t == pytest.approx(3.75 + 0.05 + 0.01, abs=0.0101)


def test_surface_loss_when_any_link_breaks_the_surface():
    # link 9 rises at 0.1 m/s from z = -0.3: above the surface after t = 3 s; the base stays deep
    def links(t, p):
        ls = np.tile(p, (9, 1))
        ls[8, 2] = -0.3 + 0.1 * t
        return ls

    cfg = quiet(latency_s=0.02, jitter_s=0.003, noise_position_m=0.0)
    frames = run(cfg, 9, 500, links)
    for f in frames:
        above = -0.3 + 0.1 * f.sample_t > 0.0
        assert f.valid == (not above)
        assert f.reason == ("surface" if above else "")
    assert any(not f.valid for f in frames) and any(f.valid for f in frames)


def test_reason_priority_surface_over_volume_over_dropout():
    cfg = quiet(
        dropout_p_enter=1.0,
        dropout_p_exit=1e-9,
        volume_center_m=(1e5, 0.0, -5.0),
        latency_s=0.0,
        jitter_s=0.0,
    )
    m = MocapModel(cfg, 0)
    p, q = truth(0.0)
    m.add_truth(0.0, p, q, np.tile(p, (9, 1)))
    assert m.frame(0.0).reason == "volume"
    m.add_truth(0.01, p, q, np.tile([0.0, 0.0, 0.2], (9, 1)))
    assert m.frame(0.01).reason == "surface"
    cfg = quiet(dropout_p_enter=1.0, dropout_p_exit=1e-9, latency_s=0.0, jitter_s=0.0)
    m = MocapModel(cfg, 0)
    m.add_truth(0.0, p, q)
    f = m.frame(0.0)
    assert (f.valid, f.reason) == (False, "dropout")
    np.testing.assert_array_equal(f.position, np.zeros(3))


def test_start_is_held_at_the_first_sample():
    cfg = quiet(latency_s=0.03, jitter_s=0.0, noise_position_m=0.0, noise_orientation_deg=0.0)
    frames = run(cfg, 0, 10)
    assert [f.sample_t for f in frames[:4]] == [0.0, 0.0, 0.0, 0.0]
    assert frames[5].sample_t == pytest.approx(0.02)
    assert all(f.valid for f in frames)


@pytest.mark.parametrize(
    "args, word",
    [
        ((0.0, [np.nan, 0, 0], [0, 0, 0, 1]), "position"),
        ((0.0, [0, 0], [0, 0, 0, 1]), "position"),
        ((0.0, [0, 0, 0], [0, 0, 0, 2.0]), "unit quaternion"),
        ((float("inf"), [0, 0, 0], [0, 0, 0, 1]), "non-finite"),
    ],
)
def test_bad_truth_raises(args, word):
    m = MocapModel(MocapConfig(), 0)
    with pytest.raises(ValueError, match=word):
        m.add_truth(*args)


def test_bad_call_order_raises():
    m = MocapModel(MocapConfig(), 0)
    with pytest.raises(ValueError, match="no truth"):
        m.frame(0.0)
    m.add_truth(1.0, [0, 0, -1], [0, 0, 0, 1])
    with pytest.raises(ValueError, match="before the last sample"):
        m.add_truth(0.5, [0, 0, -1], [0, 0, 0, 1])
    m.frame(1.0)
    with pytest.raises(ValueError, match="not after the previous frame"):
        m.frame(1.0)
    with pytest.raises(ValueError, match="MocapConfig"):
        MocapModel({"rate_hz": 100}, 0)
