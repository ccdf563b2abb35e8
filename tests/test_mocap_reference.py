"""mocap_bridge.model against its reference path: the straightforward per-frame numpy formulation (every
stream drawn every frame, np.linalg.norm, numpy quaternions), kept here. The model's plain-float, batched
implementation must give the same frames bit for bit (== on every float, signs of zero included)."""

import math

import numpy as np
import pytest

from mocap_bridge import model as mm
from mocap_bridge.config import MocapConfig


# -- the reference path -------------------------------------------------------------------------------------
def ref_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def ref_exp(rotvec):
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.concatenate([0.5 * rotvec, [1.0]]) / np.sqrt(1.0 + 0.25 * angle * angle)
    return np.concatenate([np.sin(0.5 * angle) / angle * rotvec, [np.cos(0.5 * angle)]])


def ref_log(q):
    q = q if q[3] >= 0.0 else -q
    s = float(np.linalg.norm(q[:3]))
    if s < 1e-12:
        return 2.0 * q[:3]
    return 2.0 * np.arctan2(s, q[3]) / s * q[:3]


def ref_slerp(q0, q1, s):
    if q0 @ q1 < 0.0:
        q1 = -q1
    return ref_mul(q0, ref_exp(s * ref_log(ref_mul(np.array([-q0[0], -q0[1], -q0[2], q0[3]]), q1))))


def ref_frames(cfg, seed, truths, frame_times):
    """Frames as (t, sample_t, valid, reason, position, quaternion, outlier), the whole history kept."""
    rj, rn, rd, ro = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    lo = np.asarray(cfg.volume_center_m) - 0.5 * np.asarray(cfg.volume_size_m)
    hi = lo + np.asarray(cfg.volume_size_m)
    sigma_theta = np.deg2rad(cfg.noise_orientation_deg)
    ts, hist, lost, out = [], [], False, []
    truths = iter(truths)
    for t in frame_times:
        while not ts or ts[-1] < t:  # truth up to the frame instant (lockstep-like)
            tt, p, q, links = next(truths)
            q = np.asarray(q, dtype=float)
            ts.append(tt)
            hist.append((np.asarray(p, dtype=float), q / float(np.linalg.norm(q)), np.asarray(links)))
        jitter = cfg.jitter_s * rj.random()
        noise = rn.standard_normal(6)
        u_chain = rd.random()
        u_outlier = ro.random()
        direction = ro.standard_normal(3)
        e = t - cfg.latency_s - jitter
        if e <= ts[0]:
            sample_t, (pos, quat, links) = ts[0], hist[0]
        elif e >= ts[-1]:
            sample_t, (pos, quat, links) = ts[-1], hist[-1]
        else:
            i = int(np.searchsorted(ts, e, side="right")) - 1
            s = (e - ts[i]) / (ts[i + 1] - ts[i])
            (p0, q0, l0), (p1, q1, l1) = hist[i], hist[i + 1]
            sample_t, pos, links = e, (1.0 - s) * p0 + s * p1, (1.0 - s) * l0 + s * l1
            quat = ref_slerp(q0, q1, s)
        lost = (not (u_chain < cfg.dropout_p_exit)) if lost else (u_chain < cfg.dropout_p_enter)
        if np.any(links[:, 2] > cfg.surface_z_m):
            reason = "surface"
        elif np.any(pos < lo) or np.any(pos > hi):
            reason = "volume"
        else:
            reason = "dropout" if lost else ""
        if reason:
            out.append((t, float(sample_t), False, reason, [0.0] * 3, [0.0, 0.0, 0.0, 1.0], False))
            continue
        mp = pos + cfg.noise_position_m * noise[:3]
        outlier = bool(u_outlier < cfg.outlier_p)
        if outlier:
            norm = float(np.linalg.norm(direction))
            mp = mp + cfg.outlier_m * (direction / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0]))
        mq = ref_mul(quat, ref_exp(sigma_theta * noise[3:]))
        mq /= np.linalg.norm(mq)
        out.append((t, float(sample_t), True, "", mp.tolist(), mq.tolist(), outlier))
    return out


# -- the stream: a tumbling, drifting robot whose head breaks the surface and whose base leaves the box
def truth_stream(n, dt=0.01):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    out = []
    for k in range(n):
        t = k * dt * (1.0 + 1e-15)  # stamps that are not the frame instants' floats: interpolation near s = 1
        p = np.array([-4.0 + 0.01 * k, 0.2 * math.sin(0.01 * k), -0.8])
        q = np.array([*(math.sin(0.6 * t) * axis), math.cos(0.6 * t)])  # through w < 0 after ~5 s
        q *= 1.0 + 1e-12 * math.sin(k)  # not quite unit: the model normalizes
        links = np.tile(p, (9, 1)) + np.arange(9)[:, None] * [0.6, 0.0, 0.0]
        if 300 <= k < 320:
            links[8, 2] = 0.02  # head above the surface
        if 500 <= k < 510:
            p = p.copy()
            p[1], q = -0.0, np.array([0.0, -0.0, 0.0, 1.0])  # zeros: their signs come from the noise
        out.append((t, p.tolist(), q.tolist(), links.tolist()))
    return out  # x passes the box's far end (5 m) at k = 900


CONFIGS = {
    "ideal": {"profile": "ideal"},
    "lab": {"profile": "lab"},
    "lab_busy": {"profile": "lab", "dropout_p_enter": 0.05, "outlier_p": 0.05, "latency_s": 0.005},
    "noise_only": {"profile": "ideal", "noise_position_m": 0.002, "noise_orientation_deg": 0.5},
    "late_no_jitter": {"profile": "lab", "jitter_s": 0.0, "latency_s": 0.013, "noise_orientation_deg": 0.0},
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_frames_equal_the_reference_path_bit_for_bit(name):
    cfg = MocapConfig.from_mapping(CONFIGS[name])
    n = 1200  # more than one batch of draws (BATCH = 1024)
    truths = truth_stream(n + 1)
    times = [k * 0.01 for k in range(n)]
    ref = ref_frames(cfg, 11, truths, times)
    model = mm.MocapModel(cfg, np.random.SeedSequence(11))
    it = iter(truths)
    got = []
    for k, t in enumerate(times):
        while model.last_truth_t is None or model.last_truth_t < t:
            model.add_truth(*next(it))
        if k % 7 == 0:
            model.prefetch()  # whenever it is called, the draws are the same
        f = model.frame(t)
        got.append((f.t, f.sample_t, f.valid, f.reason, f.position, f.quaternion, f.outlier))
    signs = lambda fs: [[math.copysign(1.0, v) for v in f[4] + f[5]] for f in fs]  # noqa: E731
    assert got == ref and signs(got) == signs(ref)
    reasons = {f[3] for f in got}
    assert {"", "surface", "volume"} <= reasons
    if name == "lab_busy":
        assert "dropout" in reasons and any(f[6] for f in got)


def test_helpers_equal_the_numpy_formulation_bit_for_bit():
    rng = np.random.default_rng(3)
    scales = [1e-14, 1e-12, 1e-9, 1e-3, 0.3, 1.0, 3.0]
    for _ in range(4000):
        v = rng.normal(size=3) * rng.choice(scales)
        assert mm.quat_exp(v).tolist() == ref_exp(v).tolist()
        q = ref_exp(rng.normal(size=3) * rng.choice(scales)) * rng.choice([1.0, -1.0])
        assert mm.quat_log(q).tolist() == ref_log(q).tolist()
        q0, q1 = ref_exp(rng.normal(size=3)), ref_exp(rng.normal(size=3))
        s = float(rng.choice([rng.random(), 1.0 - 1e-14, 1e-14]))
        assert mm.slerp(q0, q1, s).tolist() == ref_slerp(q0, q1, s).tolist()
        assert mm.quat_multiply(q0, q1).tolist() == ref_mul(q0, q1).tolist()
        x = rng.normal(size=4) * rng.choice(scales)
        assert mm._norm4(*x.tolist()) == float(np.linalg.norm(x))
        assert mm._norm3(*x[:3].tolist()) == float(np.linalg.norm(x[:3]))
    for zero in ([0.0, -0.0, 0.0], [-0.0, -0.0, -0.0]):  # first-order branch: the signs of zero carry through
        assert [math.copysign(1, c) for c in mm.quat_exp(np.array(zero))] == [
            math.copysign(1, c) for c in ref_exp(np.array(zero))
        ]


def test_a_batch_of_draws_is_the_same_numbers_as_single_draws():
    ss = np.random.SeedSequence(9)
    a, b = np.random.default_rng(ss), np.random.default_rng(ss)
    assert (
        np.concatenate([a.standard_normal(6) for _ in range(300)]).tolist()
        == b.standard_normal(1800).tolist()
    )
    assert [a.random() for _ in range(300)] == b.random(300).tolist()


@pytest.mark.parametrize(
    "links, word",
    [
        ([[0.0, 0.0, -1.0]] * 8 + [[0.0, np.nan, -1.0]], r"expected finite \(n, 3\), got \(9, 3\)"),
        ([[0.0, 0.0, -1.0]] * 8 + [[0.0, -1.0]], "setting an array element|inhomogeneous"),
        ([], r"got \(0,\)"),
        (np.zeros((9, 2)), r"got \(9, 2\)"),
    ],
)
def test_bad_link_positions_raise_as_before(links, word):
    m = mm.MocapModel(MocapConfig(), 0)
    with pytest.raises(ValueError, match=word):
        m.add_truth(0.0, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0], links)
    m.add_truth(0.0, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0], np.zeros((0, 3)))  # no links: never "surface"
    assert m.frame(0.03).valid
