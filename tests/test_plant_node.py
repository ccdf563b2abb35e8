"""plant_emulator node: initial state and conversions, then real `python -m plant_emulator` processes on real
Zenoh (loopback) — alone with the test as the driver, and chained with the mocap bridge and the thruster
driver with the test as the controller."""

import json
import math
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
from bus.messages import TOPICS, Desired, DriverCommand, OpsEvent
from bus.session import env_for, launcher_configs
from plant_emulator.node import euler_to_quaternion, initial_state

PERIOD_NS = 10_000_000


def test_initial_state_from_the_reference():
    sc = {
        "reference": {
            "x_m": [0.5, 1.0],
            "y_m": 0.2,
            "z_m": [-0.7, -0.5],
            "yaw_deg": [90.0, 0.0],
            "shape": "c_shape",
            "shape_angle_deg": 55.0,
        }
    }
    s = initial_state(sc, 8)
    assert s["position"] == (0.5, 0.2, -0.7)
    np.testing.assert_allclose(s["quaternion"], [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    np.testing.assert_allclose(np.degrees(s["q"]), [55, 0, 55, 0, 55, 0, 55, 0])
    s = initial_state({"reference": {"q_deg": [[1, 2, 3, 4, 5, 6, 7, 8], [0] * 8]}}, 8)
    np.testing.assert_allclose(np.degrees(s["q"]), [1, 2, 3, 4, 5, 6, 7, 8])
    assert initial_state({}, 8)["position"] == (0.0, 0.0, -1.0)
    np.testing.assert_allclose(np.degrees(initial_state({}, 8)["q"]), [45, 0] * 4)  # the default C-shape
    np.testing.assert_allclose(initial_state({"reference": {"shape": "i_shape"}}, 8)["q"], 0.0)
    s = initial_state({"reference": {"q_deg": [10, 0, 10, 0, 10, 0, 10, 0]}}, 8)
    np.testing.assert_allclose(np.degrees(s["q"]), [10, 0] * 4)
    with pytest.raises(ValueError, match="q_deg"):
        initial_state({"reference": {"q_deg": [[1, 2]]}}, 8)


def test_euler_to_quaternion_is_fossens_zyx():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    for _ in range(5):
        r, p, y = rng.uniform(-1, 1, 3)
        np.testing.assert_allclose(
            Rotation.from_quat(euler_to_quaternion(r, p, y)).as_matrix(),
            Rotation.from_euler("ZYX", [y, p, r]).as_matrix(),
            atol=1e-12,
        )


# --- processes -------------------------------------------------------------------------------------------


def scenario(tmp_path, duration_s, profile="ideal", seed=3, mocap=None, **plant):
    sc = {
        "scenario": {"name": "t", "mode": "lockstep", "duration_s": duration_s, "seed": seed},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "rates": {"controller_hz": 100.0, "sensors_hz": 100.0, "truth_hz": 100.0, "mocap_hz": 100.0},
        "plant": {"profile": profile, **plant},
        "mocap": mocap or {"profile": "ideal"},
        "driver": {"watchdog_timeout_s": 0.1},
        "reference": {"x_m": 0.0, "y_m": 0.0, "z_m": -1.0, "shape": "c_shape", "shape_angle_deg": 45.0},
    }
    path = tmp_path / f"scenario-{uuid.uuid4().hex[:6]}.json"
    path.write_text(json.dumps(sc))
    return path


class Rig:
    def __init__(self, tmp_path, path, nodes, publish):
        self.run_id = f"t-{uuid.uuid4().hex[:8]}"
        hub, node_cfg = launcher_configs()
        self.ctl = Control(self.run_id, hub)
        self.out = Outlet(self.ctl.session, self.run_id, "test", publish)
        self.sub = PassiveSubscriber(self.ctl.session, self.run_id)
        self.prefix = keys.run_prefix(self.run_id) + "/"
        self.logs, self.procs = {}, {}
        for n in nodes:
            self.logs[n] = open(tmp_path / f"{n}-{self.run_id}.log", "w+")  # noqa: SIM115
            self.procs[n] = subprocess.Popen(
                [sys.executable, "-m", n, "--scenario", str(path), "--run-id", self.run_id],
                env={**os.environ, **env_for(node_cfg)},
                stdout=self.logs[n],
                stderr=subprocess.STDOUT,
            )
        self.got: dict[str, dict[int, object]] = {}
        self.raw: dict[str, dict[int, bytes]] = {}
        self.events: list[OpsEvent] = []
        end = time.monotonic() + 30
        while not set(nodes) <= self.ctl.alive():
            dead = {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}
            assert not dead and time.monotonic() < end, f"not alive: {dead}\n{self.text()}"
            time.sleep(0.05)

    def pump(self, timeout_s=0.0):
        item = self.sub.get(timeout_s)
        while item is not None:
            key, payload, _ = item
            suffix = key[len(self.prefix) :]
            if suffix in TOPICS and suffix != "ops/events":
                m = decode(TOPICS[suffix], payload, key)
                self.got.setdefault(suffix, {})[m.tick] = m
                self.raw.setdefault(suffix, {})[m.tick] = payload
            elif suffix == "ops/events":
                self.events.append(decode(OpsEvent, payload, key))
            item = self.sub.get(0.0)

    def wait(self, suffix, tick, timeout_s=15.0):
        end = time.monotonic() + timeout_s
        while tick not in self.got.get(suffix, {}):
            assert time.monotonic() < end, f"no {suffix} for tick {tick}\n{self.text()}"
            for n, p in self.procs.items():
                assert p.poll() is None, f"{n} exited {p.returncode}\n{self.text()}"
            self.pump(0.05)
        return self.got[suffix][tick]

    def text(self):
        out = []
        for n, log in self.logs.items():
            log.flush()
            log.seek(0)
            out.append(f"--- {n}\n{log.read()}")
        return "\n".join(out)

    def finish(self):
        codes = {n: p.wait(timeout=15) for n, p in self.procs.items()}
        self.pump(0.3)
        return codes

    def close(self):
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
            p.wait()
        self.sub.close()
        self.out.close()
        self.ctl.close()
        for log in self.logs.values():
            log.close()


def drive_plant(tmp_path, path, ticks, command):
    """The test plays the driver: driver/command k once the plant's tick k is out."""
    rig = Rig(tmp_path, path, ["plant_emulator"], ["driver/command"])
    try:
        rig.ctl.start(["plant_emulator"])
        for k in range(ticks):
            rig.wait("plant/truth", k)
            if k == 5:  # lockstep: the plant does not run ahead of its command
                time.sleep(0.2)
                rig.pump(0.0)
                assert 6 not in rig.got.get("plant/truth", {})
            thrust, torque = command(k)
            rig.out.publish(
                "driver/command",
                DriverCommand(
                    tick=k,
                    thruster_command=list(thrust),
                    joint_torque=list(torque),
                    joint_reference=[0.0] * 8,
                    armed=True,
                    watchdog=False,
                    desired_age_ns=0,
                ),
                k * PERIOD_NS,
            )
        codes = rig.finish()
        assert codes == {"plant_emulator": 0}, rig.text()
        return rig
    finally:
        rig.close()


@pytest.mark.slow
def test_plant_alone_hovers_moves_and_is_deterministic(tmp_path):
    n = 101  # 1 s
    hover = drive_plant(tmp_path, scenario(tmp_path, 1.0), n, lambda k: (np.zeros(12), np.zeros(8)))
    truth = hover.got["plant/truth"]
    assert sorted(truth) == list(range(n)) and sorted(hover.got["clock"]) == list(range(n))
    assert hover.got["clock"][40].sim_ns == 40 * PERIOD_NS
    p0, p1 = np.array(truth[0].position), np.array(truth[n - 1].position)
    assert np.linalg.norm(p1 - p0) < 1e-4  # ideal, neutrally buoyant, no input: it stays
    np.testing.assert_allclose(truth[0].q, np.radians([45, 0, 45, 0, 45, 0, 45, 0]), atol=1e-12)
    np.testing.assert_allclose(truth[0].link_position[4], truth[0].position, atol=1e-12)  # base link 5
    # ideal sensors: exactly the truth
    s = hover.got["robot/sensors"][50]
    assert s.q == truth[50].q and s.quaternion == pytest.approx(truth[50].quaternion, abs=1e-15)

    # joint torque on joint 1 moves joint 1 only in the expected direction; thrust on the body moves it
    push = drive_plant(
        tmp_path,
        scenario(tmp_path, 1.0),
        n,
        lambda k: (np.full(12, 20.0) * (k >= 10), np.array([2.0] + [0.0] * 7)),
    )
    t2 = push.got["plant/truth"]
    assert t2[n - 1].q[0] > t2[0].q[0] + 1e-3
    assert np.linalg.norm(np.array(t2[n - 1].position) - t2[0].position) > 1e-3
    np.testing.assert_allclose(t2[50].thrust, np.full(12, 12.0), atol=1e-9)  # ideal: 20 % of 60 N, at once
    np.testing.assert_allclose(t2[50].joint_torque[0], 2.0, atol=1e-12)

    again = drive_plant(
        tmp_path,
        scenario(tmp_path, 1.0),
        n,
        lambda k: (np.full(12, 20.0) * (k >= 10), np.array([2.0] + [0.0] * 7)),
    )
    assert push.raw["plant/truth"] == again.raw["plant/truth"]  # lockstep: byte-identical


@pytest.mark.slow
def test_lab_sensors_are_noisy_and_seeded(tmp_path):
    n = 61
    zero = lambda k: (np.zeros(12), np.zeros(8))  # noqa: E731
    a = drive_plant(tmp_path, scenario(tmp_path, 0.6, profile="lab", seed=3), n, zero)
    b = drive_plant(tmp_path, scenario(tmp_path, 0.6, profile="lab", seed=3), n, zero)
    c = drive_plant(tmp_path, scenario(tmp_path, 0.6, profile="lab", seed=4), n, zero)
    assert a.raw["robot/sensors"] == b.raw["robot/sensors"]
    assert a.raw["robot/sensors"] != c.raw["robot/sensors"]
    dq = np.array([np.subtract(a.got["robot/sensors"][k].q, a.got["plant/truth"][k].q) for k in range(n)])
    sigma = np.radians(0.05)
    assert abs(dq.std() - sigma) < 5 * sigma / math.sqrt(2 * dq.size)
    assert abs(dq.mean()) < 5 * sigma / math.sqrt(dq.size)


@pytest.mark.slow
def test_plant_mocap_driver_chain(tmp_path):
    """Three real processes in lockstep; the test is the controller: it answers robot/sensors and mocap/pose
    of tick k with controller/desired k. The desired pushes forward along the base link's x with the 45°
    thrusters; the chain must move the robot, the driver must map N → command, the mocap must follow."""
    nodes = ["plant_emulator", "mocap_bridge", "thruster_driver"]
    mocap = {"profile": "lab", "dropout_p_enter": 0.0, "outlier_p": 0.0}
    rig = Rig(tmp_path, scenario(tmp_path, 1.0, mocap=mocap), nodes, ["controller/desired"])
    n = 101
    try:
        rig.ctl.arm("thruster_driver")
        rig.ctl.start(nodes)
        thrust = np.zeros(12)
        thrust[[0, 1, 4, 5]] = 30.0  # the (X, ±Z) pairs of links 3 and 5: net +x
        for k in range(n):
            rig.wait("robot/sensors", k)
            rig.wait("mocap/pose", k)
            rig.out.publish(
                "controller/desired",
                Desired(tick=k, thrust=list(thrust), joint_torque=[0.0] * 8, joint_reference=[0.0] * 8),
                k * PERIOD_NS,
            )
        codes = rig.finish()
    finally:
        rig.close()
    assert codes == dict.fromkeys(nodes, 0), rig.text()
    cmd, truth, pose = rig.got["driver/command"], rig.got["plant/truth"], rig.got["mocap/pose"]
    assert sorted(cmd) == sorted(truth) == sorted(pose) == list(range(n))
    assert cmd[10].armed and cmd[10].thruster_command[0] == pytest.approx(50.0)
    np.testing.assert_allclose(truth[50].thrust[0], 30.0, atol=1e-9)  # ideal plant: the command's 30 N
    moved = np.array(truth[n - 1].position) - truth[0].position
    assert np.linalg.norm(moved) > 1e-3
    # mocap: 20 ms (+ up to 3 ms) late, and at its exposure within its noise of the interpolated truth
    for k in range(5, n):
        m = pose[k]
        assert m.valid and 20_000_000 <= k * PERIOD_NS - m.sample_ns <= 23_000_000
        j = m.sample_ns // PERIOD_NS
        s = (m.sample_ns - j * PERIOD_NS) / PERIOD_NS
        p = (1 - s) * np.array(truth[j].position) + s * np.array(truth[j + 1].position)
        assert np.linalg.norm(np.array(m.position) - p) < 0.006
    assert not [e for e in rig.events if e.kind in ("error", "stall")]


@pytest.mark.slow
def test_realtime_plant_holds_the_latest_command(tmp_path):
    """Real time: the plant ticks on its own clock, steps with the latest command (zero before the first)."""
    path = scenario(tmp_path, 0.8)
    sc = json.loads(path.read_text())
    sc["scenario"]["mode"] = "realtime"
    path.write_text(json.dumps(sc))
    rig = Rig(tmp_path, path, ["plant_emulator"], ["driver/command"])
    try:
        start_ns = rig.ctl.start(["plant_emulator"], delay_s=0.2)
        while base_ns() < start_ns + 300_000_000:
            time.sleep(0.01)
        # one command at ~0.3 s, then silence: the plant must keep applying it (zero-order hold)
        rig.out.publish(
            "driver/command",
            DriverCommand(
                tick=0,
                thruster_command=[20.0] * 12,
                joint_torque=[0.0] * 8,
                joint_reference=[0.0] * 8,
                armed=True,
                watchdog=False,
                desired_age_ns=0,
            ),
            base_ns(),
        )
        codes = rig.finish()
    finally:
        rig.close()
    assert codes == {"plant_emulator": 0}, rig.text()
    truth = rig.got["plant/truth"]
    ticks = sorted(truth)
    assert len(ticks) > 40 and ticks[-1] <= 80  # 0.8 s at 100 Hz (some may be skipped on a busy machine)
    # the tick is the node's own clock: published stamps are CLOCK_MONOTONIC, never before the tick's
    # deadline from the start instant (how soon after is the host's: benchmarks/bench_realtime.py)
    lag = [(truth[k].header.stamp_ns - start_ns) * 1e-9 - 0.01 * k for k in ticks]
    assert min(lag) >= 0.0
    early = [truth[k].thrust[0] for k in ticks if 0.01 * k < 0.25]
    late = [truth[k].thrust[0] for k in ticks if 0.01 * k > 0.45]
    assert early and max(early) == 0.0
    assert late and np.allclose(late, 12.0)  # ideal: 20 % of 60 N, held to the end


def test_2016_node_in_process_drives_the_joint_servo_from_references():
    """The node's on_tick without the bus (the real Plant): 2016 joints take angle references."""
    from bus.node import Inputs, Received, tick_outputs
    from plant_emulator.node import build

    sc = {
        "scenario": {"mode": "lockstep", "duration_s": 1.0, "seed": 0},
        "vehicle": {"model": "eelume_2016", "base_link": 1},
        "plant": {"profile": "ideal"},
        "reference": {"shape": "i_shape", "z_m": -0.7},
    }
    node, kwargs = build(sc)
    assert node.position_mode and node.m == 7 and kwargs["duration_ticks"] == 101
    ref = [0.3, 0, 0, 0, 0, 0, 0, 0]
    out = tick_outputs(node, 0, 0.0, None)
    assert out["plant/truth"].q == [0.0] * 8 and out["plant/truth"].position == [0.0, 0.0, -0.7]
    for k in range(1, 151):
        c = DriverCommand(
            tick=k - 1,
            thruster_command=[0.0] * 7,
            joint_torque=[0.0] * 8,
            joint_reference=ref,
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )
        out = tick_outputs(node, k, k * 0.01, _delivered(c, k))
    q = out["plant/truth"].q
    assert q[0] == pytest.approx(0.3, abs=0.03) and max(abs(x) for x in q[1:]) < 0.05
    assert out["clock"].sim_ns == 150 * PERIOD_NS
    # command 150 never came usable (the runner met the gate with a malformed one): the last good one is held
    before = np.array(out["plant/truth"].q)
    out = tick_outputs(node, 151, 1.51, Inputs({"driver/command": Received(c, 0)}, {}, None, 151))  # no new
    assert node.commands_held == 1 and node.commands_used[-1] == 149
    assert out["plant/truth"].q[0] == pytest.approx(0.3, abs=0.03)
    assert np.abs(np.array(out["plant/truth"].q) - before).max() < 0.01


def test_thruster_and_joint_failures_act_in_sim_time():
    """[faults] thruster_failure / joint_failure: the plant gives no thrust / no torque on that actuator from
    at_s for duration_s of sim time (the commanded value is replaced, the others are untouched)."""
    from bus.node import tick_outputs
    from plant_emulator.node import build

    faults = [
        {"kind": "thruster_failure", "index": 3, "at_s": 0.05, "duration_s": 0.1},
        {"kind": "joint_failure", "index": 2, "at_s": 0.1, "duration_s": 0.0},
    ]
    sc = {
        "scenario": {"mode": "lockstep", "duration_s": 1.0, "seed": 0},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "plant": {"profile": "ideal"},
        "faults": {"events": faults},
    }
    node, _ = build(sc)
    tick_outputs(node, 0, 0.0, None)
    thrust, torque = {}, {}
    for k in range(1, 31):
        c = DriverCommand(
            tick=k - 1,
            thruster_command=[50.0] * 12,
            joint_torque=[2.0] * 8,
            joint_reference=[0.0] * 8,
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )
        inputs = _delivered(c, k)
        tr = tick_outputs(node, k, k * 0.01, inputs)["plant/truth"]
        # truth k carries what acted over [t_{k-1}, t_k]: the command of tick k-1 under the faults at t_{k-1}
        thrust[k - 1], torque[k - 1] = tr.thrust, tr.joint_torque
    for j in range(30):
        t = 0.01 * j
        failed_thruster = 0.05 - 1e-9 <= t < 0.15 - 1e-9
        assert (thrust[j][3] == 0.0) == failed_thruster, (j, thrust[j][3])
        assert thrust[j][2] == pytest.approx(30.0) and thrust[j][4] == pytest.approx(30.0)  # 50 % of 60 N
        assert (torque[j][2] == 0.0) == (t >= 0.1 - 1e-9), (j, torque[j][2])  # duration 0: to the end
        assert torque[j][1] == pytest.approx(2.0)


def test_command_delay_takes_the_command_of_tick_k_minus_1_minus_d():
    """scenario.command_delay_ticks = 1: the gate is driver/command k-2; the step into tick 1 has no command
    (zero thrust) even with command 0 at hand, the step into tick k takes command k-2 whatever newer command
    has arrived, and a missing one is an error naming it. Real time refuses a delay."""
    from bus.node import Inputs, Received, tick_outputs
    from plant_emulator.node import build

    sc = {
        "scenario": {"mode": "lockstep", "duration_s": 1.0, "seed": 0, "command_delay_ticks": 1},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "plant": {"profile": "ideal"},
    }
    node, _ = build(sc)
    assert node.gates == [("driver/command", -2)]

    def cmd(j):
        return DriverCommand(
            tick=j,
            thruster_command=[10.0 * (j + 1)] * 12,
            joint_torque=[0.0] * 8,
            joint_reference=[0.0] * 8,
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )

    tick_outputs(node, 0, 0.0, None)
    seen = {}
    for k in range(1, 5):  # at tick k the runner has delivered commands up to k-1 (k is held back)
        new = [Received(cmd(j), 0) for j in (k - 2, k - 1) if j >= 0]
        inputs = Inputs({"driver/command": new[-1]}, {"driver/command": new}, None, k)
        seen[k] = tick_outputs(node, k, k * 0.01, inputs)["plant/truth"].thrust[0]
    assert seen[1] == 0.0  # no command for the first step
    # the step into tick k took command k-2: 10 (k-1) % of 60 N
    assert [seen[k] for k in (2, 3, 4)] == pytest.approx([6.0 * j for j in (1, 2, 3)])
    # command 5 comes malformed (the runner meets the gate without delivering it): command 4 is held once
    thrust = {}
    for k, new in ((5, [4]), (6, []), (7, [6]), (8, [])):
        got = [Received(cmd(j), 0) for j in new]
        inputs = Inputs({"driver/command": got[-1]} if got else {}, {"driver/command": got}, None, k)
        thrust[k] = tick_outputs(node, k, k * 0.01, inputs)["plant/truth"].thrust[0]
    assert [thrust[k] for k in (5, 6, 7, 8)] == pytest.approx([24.0, 30.0, 30.0, 42.0])
    assert node.commands_held == 1
    with pytest.raises(ValueError, match="command_delay_ticks"):
        build({**sc, "scenario": {**sc["scenario"], "mode": "realtime"}})


def test_a_command_that_does_not_fit_the_robot_is_held_not_applied(capsys):
    """11 thruster commands for the 12 of the 2020 robot (it decodes: the schema has no length): the plant
    holds the last good command, counts it, says so once on stderr, and goes on; the same in real time."""
    from bus.node import tick_outputs
    from plant_emulator.node import build

    def cmd(j, n=12, value=50.0):
        return DriverCommand(
            tick=j,
            thruster_command=[value] * n,
            joint_torque=[0.0] * 8,
            joint_reference=[0.0] * 8,
            armed=True,
            watchdog=False,
            desired_age_ns=0,
        )

    for mode in ("lockstep", "realtime"):
        sc = {
            "scenario": {"mode": mode, "duration_s": 1.0, "seed": 0},
            "vehicle": {"model": "eelume_2020", "base_link": 5},
            "plant": {"profile": "ideal"},
        }
        node, _ = build(sc)
        node.on_start(0)
        tick_outputs(node, 0, 0.0, None)
        thrust = []
        for k, c in ((1, cmd(0)), (2, cmd(1, n=11, value=90.0)), (3, cmd(2, value=20.0))):
            out = tick_outputs(node, k, k * 0.01, _delivered(c, k))
            thrust.append(out["plant/truth"].thrust[0])
        assert thrust == pytest.approx([30.0, 30.0, 12.0]), mode  # 50 %, held 50 %, 20 % of 60 N
        assert node.commands_held == 1
        err = capsys.readouterr().err
        assert err.count("holding the last good command") == 1 and "11 thruster commands" in err


def test_tick_times_are_the_clocks_whole_nanoseconds_at_300_hz():
    """At 300 Hz (1/300 s is not a whole number of ns) the plant's ticks are at k * period_s(300), as every
    bus Clock's, the mocap bridge's and the controller's: tick 300 is at 0.9999999 s, not 1 s."""
    from bus.clock import LockstepClock, period_s
    from bus.node import tick_outputs
    from plant_emulator.node import build

    sc = {
        "scenario": {"mode": "lockstep", "duration_s": 1.0, "seed": 0},
        "rates": {"controller_hz": 300.0, "sensors_hz": 300.0, "truth_hz": 300.0},
        "vehicle": {"model": "eelume_2020", "base_link": 5},
        "plant": {"profile": "ideal"},
    }
    node, _ = build(sc)
    assert node.period_s == period_s(300.0) != 1.0 / 300.0
    clk = LockstepClock(1.0 / 300.0)
    tick_outputs(node, 0, 0.0, None)
    c = DriverCommand(
        tick=299,
        thruster_command=[0.0] * 12,
        joint_torque=[0.0] * 8,
        joint_reference=[0.0] * 8,
        armed=True,
        watchdog=False,
        desired_age_ns=0,
    )
    out = tick_outputs(node, 300, clk.t(300), _delivered(c, 300))
    assert out["clock"].sim_ns == clk.stamp_ns(300) == 999_999_900
    assert node.plant.state.t == pytest.approx(0.9999999, abs=1e-12)


def _delivered(cmd, tick):
    """on_tick's inputs when `cmd` has arrived since the previous tick, as the runner gives them."""
    import time

    from bus.node import Inputs, Received

    r = Received(cmd, time.monotonic_ns())  # stamped on arrival (the plant's real-time command timeout)
    return Inputs({"driver/command": r}, {"driver/command": [r]}, None, tick)
