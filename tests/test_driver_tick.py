"""thruster_driver.node in process: `build` from a scenario, on_tick fed decoded Desired messages and ops
events wrapped as the runner does; the process-level tests are in test_driver_node.py."""

import copy

import numpy as np

from bus.codec import decode, encode
from bus.messages import Desired, DriverCommand, Header, OpsEvent
from bus.node import Inputs, Perf, Received
from ops import scenario
from thruster_driver.mapping import clamp_torque, force_to_command
from thruster_driver.node import build

PERIOD_NS = 10_000_000


def desired(k, m=12):
    t = k * 0.01
    d = Desired(
        tick=k,
        thrust=(75.0 * np.sin(t + np.arange(m))).tolist(),
        joint_torque=(20.0 * np.cos(t + np.arange(8))).tolist(),
        joint_reference=[0.1] * 8,
    )
    d.header = Header(seq=k, stamp_ns=k * PERIOD_NS, source="controller")
    return decode(Desired, encode(d))


def test_commands_follow_the_map_limits_and_watchdog():
    sc = copy.deepcopy(scenario.load("inspection_2020").resolved())
    node, kwargs = build(sc)
    assert kwargs["mode"] == "lockstep" and node.driver.watchdog.timeout_s == 0.1
    node.on_start(0)
    f_max = node.driver.f_max
    gap = range(100, 125)  # 25 ticks without a desired: the 0.1 s watchdog trips at tick 110
    sent = {}
    for k in range(200):
        new = {
            "controller/desired": [] if k in gap else [Received(desired(k), 0)],
            "ops/control": [Received(OpsEvent(kind="arm", node="thruster_driver"), 0)] if k == 0 else [],
        }
        out = node.on_tick(k, k * 0.01, Inputs({}, new, Perf(), k))
        c = sent[k] = out["driver/command"]
        assert type(c) is DriverCommand and c.tick == k and c.armed
        encode(c)  # a valid message
        last = k if k not in gap else 99
        age_ns = (k - last) * PERIOD_NS
        assert c.desired_age_ns == age_ns and c.watchdog == (age_ns > 100_000_000)
        if c.watchdog:
            assert c.thruster_command == [0.0] * 12 and c.joint_torque == [0.0] * 8
        else:
            d = desired(last)
            assert c.thruster_command == force_to_command(np.array(d.thrust), f_max).tolist()
            assert c.joint_torque == clamp_torque(np.array(d.joint_torque), 16.0).tolist()
        assert c.joint_reference == [0.1] * 8
        events = [e.text for e in out.get("ops/events", [])]
        rearmed = ["watchdog rearmed: desired age 0.000 s (timeout 0.1 s)"]
        assert events == (
            ["watchdog tripped: desired age 0.110 s (timeout 0.1 s)"]
            if k == 110
            else ["armed: arm from ops", *rearmed]
            if k == 0
            else rearmed
            if k == 125
            else []
        )
    assert max(max(abs(v) for v in c.thruster_command) for c in sent.values()) == 100.0
    assert node.driver.accepted == 200 - len(gap) and node.driver.watchdog.trips == 1
