"""thruster_driver node: a real `python -m thruster_driver` process on real Zenoh (loopback), lockstep and
real time, the test playing the controller and the launcher."""

import json
import os
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

from bus import keys
from bus.clock import base_ns
from bus.codec import decode
from bus.lifecycle import Control, Outlet, PassiveSubscriber
from bus.messages import Desired, DriverCommand, OpsEvent
from bus.session import env_for, launcher_configs

pytestmark = pytest.mark.slow
NAME = "thruster_driver"
PERIOD_NS = 10_000_000


def scenario(tmp_path, mode="lockstep", duration_s=0.5, **driver):
    sc = {
        "scenario": {"name": "t", "mode": mode, "duration_s": duration_s, "seed": 1},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0},
        "driver": {"watchdog_timeout_s": 0.05, **driver},
    }
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(sc))
    return path


class Rig:
    """The test's end of a run: the hub, the launcher's control, a publisher, and a passive subscription."""

    def __init__(self, tmp_path, path):
        self.run_id = f"t-{uuid.uuid4().hex[:8]}"
        hub, node_cfg = launcher_configs()
        self.ctl = Control(self.run_id, hub)
        self.out = Outlet(self.ctl.session, self.run_id, "controller", ["controller/desired"])
        self.sub = PassiveSubscriber(self.ctl.session, self.run_id)
        self.log = open(tmp_path / "node.log", "w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", NAME, "--scenario", str(path), "--run-id", self.run_id],
            env={**os.environ, **env_for(node_cfg)},
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.ctl.wait_for([NAME], timeout_s=20)
        self.commands: dict[int, DriverCommand] = {}
        self.events: list[OpsEvent] = []

    def pump(self, timeout_s=0.0):
        item = self.sub.get(timeout_s)
        while item is not None:
            key, payload, _ = item
            suffix = key[len(keys.run_prefix(self.run_id)) + 1 :]
            if suffix == "driver/command":
                c = decode(DriverCommand, payload, key)
                self.commands[c.tick] = c
            elif suffix == "ops/events":
                self.events.append(decode(OpsEvent, payload, key))
            item = self.sub.get(0.0)

    def wait_command(self, tick, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while tick not in self.commands:
            assert time.monotonic() < end, f"no driver/command for tick {tick}"
            assert self.proc.poll() is None, self.text()
            self.pump(0.05)
        return self.commands[tick]

    def text(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
        code = self.proc.wait(timeout=10)
        self.sub.close()
        self.out.close()
        self.ctl.close()
        self.log.close()
        return code


def desired(k, thrust):
    return Desired(
        tick=k, thrust=list(thrust), joint_torque=[20.0, -3.0] + [0.0] * 6, joint_reference=[0.1] * 8
    )


def test_lockstep_driver_maps_rejects_holds_and_watchdogs(tmp_path):
    rig = Rig(tmp_path, scenario(tmp_path))
    try:
        rig.ctl.arm(NAME)  # before start: held to tick 0, so arming is deterministic
        rig.ctl.start([NAME])
        good = np.linspace(-30.0, 30.0, 12)
        bad_ticks = set(range(10, 20))  # 10 wrong-length desired in a row: 100 ms > 50 ms watchdog
        for k in range(51):
            thrust = good[:7] if k in bad_ticks else good * (1.0 + 0.01 * k)
            rig.out.publish("controller/desired", desired(k, thrust), k * PERIOD_NS)
            rig.wait_command(k)
        assert rig.proc.wait(timeout=10) == 0, rig.text()
        rig.pump(0.3)
    finally:
        code = rig.close()
    assert code == 0
    c = rig.commands
    assert sorted(c) == list(range(51))
    np.testing.assert_allclose(c[3].thruster_command, good * 1.03 / 60.0 * 100.0, rtol=1e-12)
    assert c[3].joint_torque[:2] == [16.0, -3.0] and c[3].joint_reference == [0.1] * 8
    assert all(c[k].armed for k in c)
    # held: the last good (tick 9) while the age is within the timeout (ticks 10..15: age 10..60 ms)
    for k in range(10, 15):
        np.testing.assert_allclose(c[k].thruster_command, c[9].thruster_command)
        assert not c[k].watchdog and c[k].desired_age_ns == (k - 9) * PERIOD_NS
    for k in range(15, 20):
        assert c[k].watchdog and c[k].thruster_command == [0.0] * 12 and c[k].joint_torque == [0.0] * 8
    assert not c[20].watchdog and c[20].desired_age_ns == 0
    texts = [e.text for e in rig.events if e.node == NAME and e.kind == "info"]
    assert any("rejected desired #1" in t and "thrust: expected 12" in t for t in texts)
    assert any(t.startswith("watchdog tripped") for t in texts)
    assert not [e for e in rig.events if e.kind in ("error", "stall")]


def test_disarm_zeroes_and_arm_restores(tmp_path):
    rig = Rig(tmp_path, scenario(tmp_path, duration_s=0.3))
    try:
        rig.ctl.start([NAME])
        thrust = np.full(12, 30.0)
        for k in range(31):
            # Events stamped with the tick they take effect at, sent a few ticks early: they travel on another
            # publisher than controller/desired, so sent at tick k itself they could arrive after desired k.
            if k == 5:
                rig.ctl.arm(NAME, tick=10)
            if k == 15:
                rig.ctl.disarm("", tick=20)  # addressed to every node
            rig.out.publish("controller/desired", desired(k, thrust), k * PERIOD_NS)
            rig.wait_command(k)
        assert rig.proc.wait(timeout=10) == 0, rig.text()
    finally:
        rig.close()
    c = rig.commands
    for k in range(31):
        armed = 10 <= k < 20
        assert c[k].armed == armed, k
        assert c[k].thruster_command == ([50.0] * 12 if armed else [0.0] * 12), k
        assert c[k].joint_torque[0] == (16.0 if armed else 0.0)


def test_realtime_watchdog_on_wall_time(tmp_path):
    rig = Rig(
        tmp_path,
        scenario(
            tmp_path,
            mode="realtime",
            duration_s=1.2,
            armed_on_start=True,
            watchdog_timeout_s=0.1,
            latch_watchdog=False,
        ),
    )  # re-arms by itself
    try:
        start_ns = rig.ctl.start([NAME], delay_s=0.2)
        while base_ns() < start_ns:
            time.sleep(0.001)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < 1.0:
            t = time.monotonic() - t0
            if not 0.3 <= t < 0.6:  # a 300 ms gap in the controller's stream
                rig.out.publish("controller/desired", desired(k, np.full(12, 6.0)), base_ns())
            k += 1
            time.sleep(0.01)
        assert rig.proc.wait(timeout=10) == 0, rig.text()
        rig.pump(0.3)
    finally:
        rig.close()
    c = [rig.commands[k] for k in sorted(rig.commands)]
    assert len(c) > 80  # ~120 ticks at 100 Hz
    t = np.array([(x.header.stamp_ns - start_ns) * 1e-9 for x in c])
    wd = np.array([x.watchdog for x in c])
    age = np.array([x.desired_age_ns for x in c]) * 1e-9
    # the watchdog follows the wall-clock age of the last desired: tripped exactly when it exceeds 0.1 s
    live = ~wd & (t > 0.05)
    assert np.all(age[live] <= 0.1 + 1e-6) and np.all(age[wd & (t > 0.05)] > 0.1)
    gap = (t > 0.3 + 0.1 + 0.03) & (t < 0.6)
    assert gap.any() and np.all(wd[gap])
    # fresh desired commands again re-arm it (a test process late by > 0.1 s on a busy host may trip it
    # again in between: the line above checks that any such trip is the age's)
    resumed = (t > 0.65) & (t < 0.95)
    assert resumed.any() and not np.all(wd[resumed])
    assert all(x.thruster_command == ([0.0] * 12 if x.watchdog else [10.0] * 12) for x in c)
