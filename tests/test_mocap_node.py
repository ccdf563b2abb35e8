"""mocap_bridge node: a real `python -m mocap_bridge` process on real Zenoh (loopback), the test playing the
plant (plant/truth per tick) and the launcher."""

import json
import os
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
from waiting import collect

from bus import keys
from bus.clock import base_ns
from bus.codec import decode
from bus.lifecycle import Control, Outlet, PassiveSubscriber
from bus.messages import MocapPose, OpsEvent, Truth
from bus.session import env_for, launcher_configs

pytestmark = pytest.mark.slow
NAME = "mocap_bridge"
PERIOD_NS = 10_000_000


def truth(k):
    t = k * PERIOD_NS * 1e-9
    p = [0.2 * t, 0.0, -0.8]
    links = [[0.2 * t + 0.6 * (i - 4), 0.0, -0.8] for i in range(9)]
    if 30 <= k < 35:
        links[8][2] = 0.05  # the head peeks out of the water for 50 ms
    q = [0.0, 0.0, 0.0, 1.0]
    return Truth(
        tick=k,
        position=p,
        quaternion=q,
        q=[0.0] * 8,
        v=[0.2, 0, 0],
        omega=[0, 0, 0],
        qdot=[0.0] * 8,
        thrust=[0.0] * 12,
        joint_torque=[0.0] * 8,
        link_position=links,
        link_quaternion=[q] * 9,
    )


def run_bridge(tmp_path, seed, mocap, ticks=60, mocap_hz=100.0, faults=()):
    sc = {
        "scenario": {"name": "t", "mode": "lockstep", "duration_s": (ticks - 1) * 0.01, "seed": seed},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0, "mocap_hz": mocap_hz, "truth_hz": 100.0},
        "mocap": mocap,
        "faults": {"events": list(faults)},
    }
    path = tmp_path / f"scenario-{uuid.uuid4().hex[:6]}.json"
    path.write_text(json.dumps(sc))
    run_id = f"t-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    poses: dict[int, tuple[MocapPose, bytes]] = {}
    events = []
    with Control(run_id, hub) as ctl:
        out = Outlet(ctl.session, run_id, "plant_emulator", ["plant/truth"])
        sub = PassiveSubscriber(ctl.session, run_id)
        log = open(tmp_path / "node.log", "w+")  # noqa: SIM115
        proc = subprocess.Popen(
            [sys.executable, "-m", NAME, "--scenario", str(path), "--run-id", run_id],
            env={**os.environ, **env_for(node_cfg)},
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            ctl.wait_for([NAME], timeout_s=20)
            ctl.start([NAME])
            every = round(100.0 / mocap_hz)

            def pump(timeout_s):
                item = sub.get(timeout_s)
                while item is not None:
                    key, payload, _ = item
                    suffix = key[len(keys.run_prefix(run_id)) + 1 :]
                    if suffix == "mocap/pose":
                        m = decode(MocapPose, payload, key)
                        poses[m.tick] = (m, payload)
                    elif suffix == "ops/events":
                        events.append(decode(OpsEvent, payload, key))
                    item = sub.get(0.0)

            for k in range(ticks):
                out.publish("plant/truth", truth(k), k * PERIOD_NS)
                if k % every == 0:
                    end = time.monotonic() + 10
                    while k not in poses:
                        assert time.monotonic() < end and proc.poll() is None, f"no pose {k}"
                        pump(0.05)
            assert proc.wait(timeout=10) == 0
            pump(0.2)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            sub.close()
            out.close()
            log.seek(0)
            text = log.read()
            log.close()
    assert not [e for e in events if e.kind in ("error", "stall")], text
    return poses


LAB = {
    "latency_s": 0.02,
    "jitter_s": 0.004,
    "noise_position_m": 0.001,
    "noise_orientation_deg": 0.1,
    "dropout_p_enter": 0.05,
    "dropout_p_exit": 0.3,
    "outlier_p": 0.0,
}


def test_frames_late_noisy_lost_at_the_surface_and_deterministic(tmp_path):
    a = run_bridge(tmp_path, 7, LAB)
    b = run_bridge(tmp_path, 7, LAB)
    c = run_bridge(tmp_path, 8, LAB)
    assert sorted(a) == list(range(60))
    assert [a[k][1] for k in a] == [b[k][1] for k in b]  # same seed: the same bytes, header included
    assert [a[k][1] for k in a] != [c[k][1] for k in c]
    for k, (m, _) in a.items():
        assert m.frame == k
        age = k * PERIOD_NS - m.sample_ns
        if k >= 3:
            assert 20_000_000 <= age <= 24_000_000
        ts = m.sample_ns * 1e-9
        tk = np.arange(60) * 0.01
        head_z = np.interp(ts, tk, [truth(j).link_position[8][2] for j in range(60)])
        if head_z > 0.0:  # the link centre is above the surface at the exposure (interpolated truth)
            assert (m.valid, m.reason) == (False, "surface"), (k, ts)
        elif not m.valid:
            assert m.reason == "dropout"
        else:
            assert abs(m.position[0] - 0.2 * ts) < 0.006 and abs(m.position[2] + 0.8) < 0.006
    assert sum(m.reason == "surface" for m, _ in a.values()) >= 4
    assert 0 < sum(m.reason == "dropout" for m, _ in a.values()) < 30


def test_rate_below_the_tick_and_scheduled_blackout(tmp_path):
    mocap = {"profile": "ideal"}
    faults = [{"kind": "mocap_blackout", "at_s": 0.2, "duration_s": 0.1, "node": "mocap_bridge"}]
    poses = run_bridge(tmp_path, 0, mocap, ticks=61, mocap_hz=50.0, faults=faults)
    assert sorted(poses) == list(range(0, 61, 2))  # one frame every other tick
    for k, (m, _) in poses.items():
        assert m.frame == k // 2 and m.sample_ns == k * PERIOD_NS  # ideal: exposed when delivered
        t = k * 0.01
        lost_surface = 30 <= k < 35
        blackout = 0.2 <= t + 1e-12 < 0.3
        if lost_surface:
            assert m.reason == "surface"
        elif blackout:
            assert (m.valid, m.reason) == (False, "dropout"), k
        else:
            assert m.valid and m.position == pytest.approx([0.2 * t, 0.0, -0.8], abs=1e-12)
    assert np.sum([not m.valid for m, _ in poses.values()]) == 5 + 3  # blackout 20..28, surface 30..34


def test_realtime_frames_are_late_by_the_latency_on_the_wall_clock(tmp_path):
    sc = {
        "scenario": {"name": "t", "mode": "realtime", "duration_s": 0.8, "seed": 2},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0, "mocap_hz": 50.0, "truth_hz": 100.0},
        "mocap": {"profile": "ideal", "latency_s": 0.03},
    }
    path = tmp_path / "scenario-rt.json"
    path.write_text(json.dumps(sc))
    run_id = f"t-{uuid.uuid4().hex[:8]}"
    hub, node_cfg = launcher_configs()
    poses = []
    with Control(run_id, hub) as ctl:
        out = Outlet(ctl.session, run_id, "plant_emulator", ["plant/truth"])
        sub = PassiveSubscriber(
            ctl.session, run_id, [keys.key(run_id, "mocap/pose"), keys.key(run_id, "ops/events")]
        )
        with open(tmp_path / "rt.log", "w+") as log:
            proc = subprocess.Popen(
                [sys.executable, "-m", NAME, "--scenario", str(path), "--run-id", run_id],
                env={**os.environ, **env_for(node_cfg)},
                stdout=log,
                stderr=subprocess.STDOUT,
            )
            try:
                ctl.wait_for([NAME], timeout_s=20)
                start_ns = ctl.start([NAME], delay_s=0.1)
                k = 0
                while proc.poll() is None and k < 200:  # truth at ~100 Hz of wall time, x = 0.2 m/s · t
                    now = base_ns()
                    if now >= start_ns:
                        m = truth(0)
                        m.tick = k
                        m.position = [0.2 * (now - start_ns) * 1e-9, 0.0, -0.8]
                        out.publish("plant/truth", m, now)
                        k += 1
                    time.sleep(0.01)
                assert proc.wait(timeout=60) == 0
                # its shutdown counters come after its last frame
                got = collect(
                    sub,
                    lambda g: any(k.endswith("ops/events") and b'"kind":"info"' in p for k, p, _ in g),
                    what="the bridge's shutdown counters",
                )
            finally:
                if proc.poll() is None:
                    proc.kill()
                proc.wait()
            for key, payload, _ in got:
                if key.endswith("mocap/pose"):
                    poses.append(decode(MocapPose, payload, "mocap/pose"))
            sub.close()
            out.close()
    # 0.8 s at 50 Hz: at most 41 frames (a busy host may skip some; the bridge counts them as skipped ticks)
    assert 1 <= len(poses) <= 41
    assert np.all(np.diff([p.frame for p in poses]) >= 1)
    late = [p for p in poses if (p.sample_ns - start_ns) * 1e-9 > 0.05]
    assert late
    for p in late:
        # never younger than the latency (how much older is the host's scheduling: a timing bar, not here),
        # and the frame is the truth of its sample instant
        age = (p.header.stamp_ns - p.sample_ns) * 1e-9
        assert age >= 0.03 - 1e-3
        assert p.valid and abs(p.position[0] - 0.2 * (p.sample_ns - start_ns) * 1e-9) < 1e-3


def test_gate_on_the_previous_truth_gives_identical_frames():
    """Latency above one tick: the bridge gates on truth k - 1 (off the lockstep critical path), holds back a
    truth k that arrives early, and publishes the very bytes it would have with the gate on truth k."""
    from bus.codec import encode
    from bus.messages import Header
    from bus.node import Inputs, Perf, Received
    from mocap_bridge.config import MocapConfig
    from mocap_bridge.node import MocapNode, node_seed

    cfg = MocapConfig.from_mapping({**LAB, "dropout_p_enter": 0.05, "outlier_p": 0.05})
    early = MocapNode(cfg, node_seed(3), tick_hz=100.0)
    now = MocapNode(cfg, node_seed(3), tick_hz=100.0)
    now.lag, now.gates = 0, [("plant/truth", 0, 1)]  # the gate-0 behaviour, same config and seed
    assert early.gates == [("plant/truth", -1, 1), ("plant/truth", 0, 2**62)]
    assert MocapNode(MocapConfig.from_mapping({"profile": "ideal"}), 0, tick_hz=100.0).gates == [
        ("plant/truth", 0, 1)
    ]  # no latency: truth k is needed for frame k
    assert MocapNode(MocapConfig.from_mapping({**LAB, "latency_s": 0.01}), 0, tick_hz=100.0).lag == 0
    assert MocapNode(cfg, 0, lockstep=False, tick_hz=100.0).lag == 0

    def msg(k):
        m = truth(k)
        m.header = Header(seq=k, stamp_ns=k * PERIOD_NS, source="plant_emulator")
        return Received(m, 0)

    rng = np.random.default_rng(0)
    out_early, out_now, fed = [], [], 0  # `fed`: truths delivered to `early` so far
    for k in range(120):
        new = [msg(j) for j in range(fed, k + 1 if k == 0 or rng.random() < 0.3 else k)]  # sometimes k early
        fed += len(new)
        r1 = early.on_tick(k, k * 0.01, Inputs({}, {"plant/truth": new}, Perf(), k))
        r0 = now.on_tick(k, k * 0.01, Inputs({}, {"plant/truth": [msg(k)]}, Perf(), k))
        out_early.append(encode(r1["mocap/pose"]))
        out_now.append(encode(r0["mocap/pose"]))
    assert out_early == out_now
    poses = [decode(MocapPose, b) for b in out_now]
    assert {p.reason for p in poses} >= {"", "surface", "dropout"}  # the comparison covered every branch
