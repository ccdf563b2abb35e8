"""bus.lifecycle: headers filled per topic, the liveliness barrier, the passive subscription never drops."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from waiting import collect, subscribed

from bus.clock import base_ns
from bus.codec import decode
from bus.lifecycle import Control, Outlet, PassiveSubscriber, start_run
from bus.messages import ClockTick, OpsEvent, RobotSensors
from bus.session import env_for, launcher_configs, open_session

TOY_CHAIN = str(Path(__file__).with_name("toy_chain.py"))
"""The toy chain of the bus tests (python tests/toy_chain.py ROLE ...)."""


def test_outlet_fills_headers_and_checks_types():
    hub, node = launcher_configs()
    with open_session(hub) as s_hub, open_session(node) as s_node:
        sub = PassiveSubscriber(s_hub, "hdr")
        subscribed(s_node, "aiauv/hdr/clock")
        out = Outlet(s_node, "hdr", "plant", ["clock"])
        for k in range(3):
            out.publish("clock", ClockTick(tick=k, sim_ns=k), stamp_ns=1000 + k)
        with pytest.raises(ValueError, match="carries ClockTick"):
            out.publish("clock", OpsEvent(kind="info"), 0)
        with pytest.raises(ValueError, match="unknown topic"):
            out.publish("plant/velocity", ClockTick(tick=0, sim_ns=0), 0)
        got = collect(sub, lambda g: len(g) >= 3, what="3 clock messages")
        heads = [decode(ClockTick, p).header for _, p, _ in got]
        assert [(h.seq, h.stamp_ns, h.source) for h in heads] == [
            (0, 1000, "plant"),
            (1, 1001, "plant"),
            (2, 1002, "plant"),
        ]
        out.close()
        sub.close()


def test_passive_subscriber_never_drops_a_burst():
    hub, node = launcher_configs()
    n = 5000
    with open_session(hub) as s_hub, open_session(node) as s_node:
        sub = PassiveSubscriber(s_hub, "burst")
        subscribed(s_node, "aiauv/burst/robot/sensors")
        out = Outlet(s_node, "burst", "plant")
        msg = RobotSensors(tick=0, sample_ns=0, quaternion=[0, 0, 0, 1.0], q=[0.1] * 8)
        for k in range(n):
            msg.tick = k
            out.publish("robot/sensors", msg, k)
        got = []
        end = time.monotonic() + 60
        while len(got) < n and time.monotonic() < end:
            time.sleep(0.05)  # a slow consumer: samples wait in the queue, none is dropped
            got += sub.drain()
        seqs = [decode(RobotSensors, p).header.seq for _, p, _ in got]
        assert seqs == list(range(n))
        assert all(t2 >= t1 for (_, _, t1), (_, _, t2) in zip(got, got[1:], strict=False))
        out.close()
        sub.close()


def test_barrier_waits_for_every_token_and_sees_them_go():
    hub, node = launcher_configs()
    env = dict(os.environ, **env_for(node))
    with Control("barrier", hub) as ctl:
        sub = PassiveSubscriber(ctl.session, "barrier")
        procs = [
            subprocess.Popen(
                [sys.executable, TOY_CHAIN, role, "--run-id", "barrier", "--ticks", "20"],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
            )
            for role in ("plant", "controller", "driver")
        ]
        try:
            t0 = time.monotonic()
            start_ns = start_run(ctl, ["plant", "controller", "driver"], timeout_s=20, delay_s=0.0)
            assert ctl.alive() == {"plant", "controller", "driver"}
            assert abs(start_ns - base_ns()) < 1e9 and time.monotonic() - t0 < 20
            codes = [p.wait(60) for p in procs]
        finally:
            for p in procs:
                p.kill()
                p.communicate()
        assert codes == [0, 0, 0]
        assert ctl.wait_gone(["plant", "controller", "driver"], 30)
        got = collect(
            sub,
            lambda g: sum(k.endswith("ops/events") and b'"kind":"info"' in p for k, p, _ in g) >= 3,
            what="the three nodes' shutdown counters",
        )
        evs = [decode(OpsEvent, p) for k, p, _ in got if k.endswith("ops/events")]
        start = [e for e in evs if e.kind == "start"]
        assert len(start) == 1 and start[0].nodes == ["controller", "driver", "plant"]
        assert start[0].start_ns == start_ns and start[0].header.source == "ops"
        assert sorted(e.node for e in evs if e.kind == "info") == ["controller", "driver", "plant"]


def test_outlet_check_first_validates_the_first_message_and_always_refuses_nan():
    from bus.codec import DecodeError, EncodeError

    hub, node = launcher_configs()
    with open_session(hub) as s_hub, open_session(node) as s_node:
        sub = PassiveSubscriber(s_hub, "chk")
        subscribed(s_node, "aiauv/chk/robot/sensors")
        out = Outlet(s_node, "chk", "plant", ["robot/sensors"], check="first")
        bad = RobotSensors(tick=0, sample_ns=0, quaternion=[0, 0, 0, 1.0], q=[0.1] * 7)  # 7 joints, not 8
        with pytest.raises(EncodeError, match=r"\$\.q"):
            out.publish("robot/sensors", bad, 0)  # the first message of the topic is validated ...
        good = RobotSensors(tick=0, sample_ns=0, quaternion=[0, 0, 0, 1.0], q=[0.1] * 8)
        out.publish("robot/sensors", good, 0)
        out.publish("robot/sensors", bad, 1)  # ... the later ones only by their receivers' decoders
        with pytest.raises(EncodeError, match="non-finite"):
            out.publish(
                "robot/sensors",
                RobotSensors(tick=2, sample_ns=0, quaternion=[0, 0, 0, float("nan")], q=[0.1] * 8),
                2,
            )
        got = [p for _, p, _ in collect(sub, lambda g: len(g) >= 2, what="the two sensor messages")]
        assert decode(RobotSensors, got[0]).header.seq == 0
        with pytest.raises(DecodeError, match=r"\$\.q"):
            decode(RobotSensors, got[1], "robot/sensors")
        with pytest.raises(ValueError, match="check"):
            Outlet(s_node, "chk", "plant", check="never")
        out.close()
        sub.close()
