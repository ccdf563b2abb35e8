"""A malformed message on a lockstep gate must not stall the run: the gate counts as met for its tick, the
node keeps its last good input, and the malformed message is counted (real Runner, real Zenoh on loopback)."""

import dataclasses
import threading

import zenoh
from waiting import subscribed

from bus import keys
from bus.codec import encode
from bus.messages import Desired, Header
from bus.node import Runner
from bus.session import launcher_configs, open_session


class Listener:
    name, rate_hz = "driver", 100.0
    subscriptions = {"controller/desired": Desired}
    publications = {}
    gates = [("controller/desired", 0)]

    def __init__(self):
        self.seen = []  # (tick, tick of the latest good message)

    def on_tick(self, tick, t, inputs):
        msg = inputs["controller/desired"]
        self.seen.append((tick, None if msg is None else msg.tick))


def good(tick):
    msg = Desired(tick=tick, thrust=[1.0] * 12, joint_torque=[0.0] * 8, joint_reference=[0.0] * 8)
    msg.header = Header(seq=tick, stamp_ns=tick * 10_000_000, source="controller")
    return encode(msg)


def test_malformed_gate_message_is_counted_and_does_not_stall():
    hub, node_cfg = launcher_configs()
    node = Listener()
    node_cfg = dataclasses.replace(node_cfg, lockstep_timeout_s=3.0)
    runner = Runner(node, "malformed", "lockstep", bus=node_cfg, duration_ticks=3, wait_start=False)
    with open_session(hub) as session:
        key = keys.key("malformed", "controller/desired")
        pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        thread = threading.Thread(target=lambda: setattr(runner, "code", runner.run()))
        thread.start()
        subscribed(session, key)  # the node's subscription has reached us
        pub.put(good(0))
        bad = good(1).replace(b'"thrust":[1.0', b'"thrust":["x"', 1)
        assert bad != good(1)
        pub.put(bad)
        pub.put(good(2))
        thread.join(timeout=10)
        assert not thread.is_alive()
    assert runner.code == 0
    assert node.seen == [(0, 0), (1, 0), (2, 2)]  # tick 1 ran on the last good input
    assert runner.perf.malformed == 1
