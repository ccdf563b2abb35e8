"""mocap_bridge.node in process: `build` from a scenario, on_tick fed what the runner would hand it (decoded
Truth messages wrapped in bus.node.Received), after_tick. Process-level tests: test_mocap_node.py."""

import copy
import math

import numpy as np
import pytest

from bus.codec import decode, encode
from bus.messages import Header, MocapPose, Truth
from bus.node import Inputs, Perf, Received
from mocap_bridge.node import build
from ops import scenario

PERIOD_NS = 10_000_000


def inspection(**sections):
    sc = copy.deepcopy(scenario.load("inspection_2020").resolved())
    for name, patch in sections.items():
        sc.setdefault(name, {}).update(patch)
    return sc


def truth(k):
    """Truth k as the runner delivers it: encoded by the plant, decoded here (plain lists of floats)."""
    t = k * 0.01
    p = [0.1 * t, 0.05 * math.sin(t), -1.0 + 0.02 * t]
    half = 0.5 * 0.3 * t  # rolling at 0.3 rad/s about x
    q = [math.sin(half), 0.0, 0.0, math.cos(half)]
    links = [[p[0] + 0.6 * (i - 4), p[1], p[2]] for i in range(9)]
    m = Truth(
        tick=k,
        position=p,
        quaternion=q,
        q=[0.0] * 8,
        v=[0.1, 0, 0],
        omega=[0.3, 0, 0],
        qdot=[0.0] * 8,
        thrust=[0.0] * 12,
        joint_torque=[0.0] * 8,
        link_position=links,
        link_quaternion=[q] * 9,
    )
    m.header = Header(seq=k, stamp_ns=k * PERIOD_NS, source="plant_emulator")
    return decode(Truth, encode(m))


def tick(node, k, new):
    return node.on_tick(k, k * 0.01, Inputs({}, {"plant/truth": [Received(m, 0) for m in new]}, Perf(), k))


def test_truth_decimation_uses_the_one_rate_check():
    node, _ = build(inspection(rates={"truth_hz": 50.0}))
    assert node.gates == [("plant/truth", 0, 2)]
    assert build(inspection())[0].gates == [("plant/truth", 0, 1)]
    for bad in (30.0, 200.0):  # does not divide 100 Hz; faster than the tick
        with pytest.raises(ValueError, match=r"rates\.truth_hz"):
            build(inspection(rates={"truth_hz": bad}))


def test_ideal_profile_pose_is_the_truth_at_each_tick():
    node, kwargs = build(inspection())
    assert kwargs["mode"] == "lockstep" and node.lag == 0
    node.on_start(0)
    for k in range(200):
        m = truth(k)
        out = tick(node, k, [m])["mocap/pose"]
        assert (out.tick, out.frame, out.sample_ns, out.valid, out.reason) == (k, k, k * PERIOD_NS, True, "")
        # the truth's stamp k·1e7·1e-9 and the tick's k·0.01 differ in the last bit on some ticks: then the
        # pose is interpolated a hair before truth k, within 1e-15 of it
        np.testing.assert_allclose(out.position, m.position, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out.quaternion, m.quaternion, rtol=0, atol=1e-15)
        assert type(out.position) is list and all(type(v) is float for v in out.position + out.quaternion)
    assert node.published == 200 and node.invalid == {}


def test_prefetch_after_the_tick_leaves_the_frames_unchanged():
    """after_tick draws the next batch off the critical path; with or without it the bytes are the same,
    across batch boundaries (BATCH = 1024 frames), in the lab profile with every random effect on."""
    sc = inspection(mocap={"profile": "lab", "dropout_p_enter": 0.05, "outlier_p": 0.05})
    a, b = build(sc)[0], build(sc)[0]
    assert a.lag == 1  # 20 ms latency: frame k from truths up to k - 1
    a.on_start(0)
    b.on_start(0)
    out_a, out_b = [], []
    for k in range(1100):
        out_a.append(encode(tick(a, k, [truth(k)])["mocap/pose"]))
        a.after_tick(k, k * 0.01)
        out_b.append(encode(tick(b, k, [truth(k)])["mocap/pose"]))
    assert out_a == out_b
    poses = [decode(MocapPose, x) for x in out_a]
    assert {p.reason for p in poses} == {"", "dropout"} and 0 < a.invalid["dropout"] < 1100
