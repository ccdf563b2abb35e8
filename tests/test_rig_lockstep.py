"""The rig end to end in lockstep (issue 4): the five processes of ``ops run`` (plant, mocap bridge,
controller, thruster driver, recorder) on real Zenoh, 30 s of sim time of the 2020 C-shape (55 deg, Section
2.4.3) with the adaptive GSTA (Table 6.1) in the ideal profile, stopped cleanly; the MCAP log holds every
topic at its rate with no sequence gap, the loop closes tick by tick (desired k -> command k -> thrust of
step k), the tracking meets the closed-loop test's bounds after the transient, and every recorded payload is
the in-process transport's (ops.inproc: the same nodes in one process, no bus), wall-clock fields aside.
Then determinism in the lab profile: two runs with one seed record the same bytes, another seed gives other
mocap noise.

The reference: the C-shape at (0, 0, -1 m), then a 0.2 m surge and a 5 deg yaw set-point change at 5 s
through the third-order filter (ops/scenarios/inspection_2020_short.toml without its joint circle). The
controller is the scenario's own (preset Table 6.1 with its documented starting gains, the scenario's EKF
settings); the bounds asserted are tests/test_controller_closed_loop.py's.
"""

from __future__ import annotations

import json

import msgspec
import numpy as np
import pytest
from rig_helpers import (
    PER_TICK,
    WALL_CLOCK_FIELDS,
    expected_count,
    launch,
    load,
    quaternion_angle_deg,
    tracking_errors,
)

import vehicle
from bus.messages import TOPICS
from mocap_bridge.config import MocapConfig

pytestmark = pytest.mark.slow

DURATION_S = 30.0
TRANSIENT_S = 15.0  # the set-point change at 5 s has settled (the filter at 0.8 rad/s: ~10 s)
BOUND_POSITION_M, BOUND_ORIENTATION_DEG, BOUND_JOINT_DEG = 0.01, 1.0, 1.0  # the closed-loop test's bounds
PUBLISHER = {
    "clock": "plant_emulator",
    "plant/truth": "plant_emulator",
    "robot/sensors": "plant_emulator",
    "mocap/pose": "mocap_bridge",
    "controller/desired": "controller",
    "controller/telemetry": "controller",
    "driver/command": "thruster_driver",
}
"""docs/ARCHITECTURE.md's key table: who publishes what."""


def scenario():
    # the scenario's own preset (Table 6.1 with its documented starting gains) and its own EKF settings
    return load("inspection_2020_short", scenario__duration_s=DURATION_S, reference__pattern="none")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return launch(scenario(), tmp_path_factory.mktemp("lockstep"))


def test_the_run_completes_and_every_process_stops_cleanly(run):
    assert run.outcome.ok, run.explain()
    assert run.outcome.reason == "completed"
    assert run.outcome.sim_time_s == pytest.approx(DURATION_S)
    assert run.outcome.exit_codes == {n: 0 for n in {*PUBLISHER.values(), "recorder"}}
    for node in set(PUBLISHER.values()):  # each runner closed normally: its shutdown perf counters are logged
        perf = run.log.perf(node)
        assert perf is not None, f"{node} logged no shutdown counters"
        assert perf["malformed"] == 0 and perf["stale"] == 0
    assert run.log.summary is not None, "the recorder did not finish its file"


def test_every_topic_at_its_rate_without_gaps(run):
    log, resolved = run.log, run.resolved
    assert log.run_ids == {run.run_dir.name}
    assert log.suffixes() == set(TOPICS)
    n_ticks = expected_count(resolved, "clock")
    assert n_ticks == round(DURATION_S * 100) + 1
    for suffix in (*PER_TICK, "mocap/pose"):
        want = expected_count(resolved, suffix)
        assert log.count(suffix) == want, (suffix, log.count(suffix), want)
        assert log.ticks(suffix) == list(range(want)), suffix  # one per tick, in order, none twice
        assert log.seq_gaps(suffix) == {PUBLISHER[suffix]: []}, suffix
    assert log.summary["gaps"] == 0
    assert log.summary["messages"] == len(log.messages)
    for suffix, stats in log.summary["topics"].items():  # the recorder's own count agrees with the file
        assert stats["messages"] == log.count(suffix) and stats["gaps"] == 0 and stats["reordered"] == 0
    clocks = log.decoded("clock")  # the stamps are sim time: tick * 10 ms
    assert [c.sim_ns for c in clocks] == [k * 10_000_000 for k in range(n_ticks)]
    assert all(c.header.stamp_ns == c.sim_ns for c in clocks)


def test_the_loop_closes_tick_by_tick(run):
    """desired k -> driver command k -> the thrust the plant produced over step k (truth k+1): the ideal
    thrusters are f = u/100 F_max and the driver's map is u = 100 f / F_max (Section 2.4.2)."""
    log = run.log
    f_max = np.array([th.max_thrust_n for th in vehicle.eelume_2020().thrusters])
    desired = np.array([m.thrust for m in log.decoded("controller/desired")])
    commands = log.decoded("driver/command")
    command = np.array([m.thruster_command for m in commands])
    thrust = np.array([m.thrust for m in log.decoded("plant/truth")])
    assert all(m.armed and not m.watchdog for m in commands[1:])
    assert np.abs(desired).max() > 1.0  # the controller worked for its living
    np.testing.assert_allclose(command, np.clip(100.0 * desired / f_max, -100.0, 100.0), atol=1e-9)
    np.testing.assert_allclose(thrust[1:], command[:-1] / 100.0 * f_max, atol=1e-9)
    np.testing.assert_array_equal(thrust[0], 0.0)
    torque = np.array([m.joint_torque for m in log.decoded("plant/truth")])
    cmd_torque = np.array([m.joint_torque for m in commands])
    np.testing.assert_allclose(torque[1:], cmd_torque[:-1], atol=1e-9)


def test_tracking_within_the_closed_loop_bounds_after_the_transient(run):
    t, e_pos, e_ori = tracking_errors(run.log)
    late = t >= TRANSIENT_S
    assert late.sum() == round((DURATION_S - TRANSIENT_S) * 100) + 1
    assert e_pos[late].max() < BOUND_POSITION_M, e_pos[late].max()
    assert e_ori[late].max() < BOUND_ORIENTATION_DEG, e_ori[late].max()
    truth = run.log.decoded("plant/truth")
    tel = run.log.decoded("controller/telemetry")
    e_q = np.degrees(np.abs(np.array([m.q for m in truth]) - np.array([m.q_d for m in tel])))
    assert e_q[late].max() < BOUND_JOINT_DEG
    # the reference did move: the surge of 0.2 m and the yaw of 5 deg happened inside the run
    pd = np.array([m.position_d for m in tel])
    assert pd[-1, 0] == pytest.approx(0.2, abs=0.01) and pd[0, 0] == pytest.approx(0.0, abs=1e-9)
    qd = np.array([m.quaternion_d for m in tel])
    assert quaternion_angle_deg(qd[0], qd[-1]) == pytest.approx(5.0, abs=0.3)


_INPROC: dict = {}


def inproc_payloads(resolved: dict, suffix: str) -> list:
    """The payloads of `suffix` of the same scenario on the in-process transport (ops.inproc.run, once per
    scenario), encoded as they were put, wall-clock fields removed as in `without_wall_clock`."""
    from bus.codec import encode
    from ops import inproc

    key = json.dumps(resolved, sort_keys=True)
    if key not in _INPROC:
        _INPROC[key] = inproc.run(resolved)
    res = _INPROC[key]
    assert res.outcome.ok, res.outcome
    return strip_wall_clock(suffix, [encode(m) for m in res.messages[suffix]])


def test_the_rig_records_the_in_process_runs_bytes(run):
    """Same scenario, same nodes, no bus: every data topic of the Zenoh rig's log holds the in-process
    transport's bytes (tests/test_ops_inproc.py checks the lab profile with faults)."""
    for suffix in set(TOPICS) - {"ops/events", "ops/control"}:  # wall-clock stamps
        assert without_wall_clock(run.log, suffix) == inproc_payloads(run.resolved, suffix), suffix


# --- determinism (lab profile) ----------------------------------------------------------------------------

DET_DURATION_S = 1.5


def lab_run(tmp_path, seed):
    sc = load(
        "inspection_2020_short",
        scenario__duration_s=DET_DURATION_S,
        scenario__seed=seed,
        plant__profile="lab",
        mocap__profile="lab",
    )
    r = launch(sc, tmp_path)
    assert r.outcome.ok, r.explain()
    return r


def without_wall_clock(log, suffix):
    """The payloads of `suffix`; for topics with wall-clock fields, decoded with those fields removed."""
    return strip_wall_clock(suffix, log.payloads(suffix))


def strip_wall_clock(suffix, payloads):
    fields = WALL_CLOCK_FIELDS.get(suffix)
    if not fields:
        return payloads
    out = []
    for data in payloads:
        d = msgspec.json.decode(data)
        for f in fields:
            d.pop(f)
        out.append(d)
    return out


def test_same_seed_same_bytes_other_seed_other_noise(tmp_path):
    a, b, c = (lab_run(tmp_path, seed) for seed in (7, 7, 8))
    assert a.log.run_ids != b.log.run_ids
    for suffix in set(TOPICS) - {"ops/events", "ops/control"}:  # wall-clock perf counters, stamps
        pa, pb = without_wall_clock(a.log, suffix), without_wall_clock(b.log, suffix)
        assert len(pa) == expected_count(a.resolved, suffix)
        assert pa == pb, f"{suffix}: same seed, different payloads"
    # the lab profile is noisy, so the equality above is not that of two noise-free runs
    pose_a, pose_c = a.log.decoded("mocap/pose"), c.log.decoded("mocap/pose")
    truth = {m.tick: m for m in a.log.decoded("plant/truth")}
    valid = [(m, n) for m, n in zip(pose_a, pose_c, strict=True) if m.valid and n.valid]
    assert len(valid) > 0.9 * len(pose_a)
    noise_a = np.array([np.subtract(m.position, truth[m.tick].position) for m, _ in valid])
    sigma = MocapConfig.from_mapping(a.resolved["mocap"]).noise_position_m  # lab profile: 1 mm per axis
    assert sigma > 0
    assert np.all(np.abs(noise_a.std(axis=0) / sigma - 1.0) < 0.3), noise_a.std(axis=0)
    diff = np.array([np.subtract(m.position, n.position) for m, n in valid])
    assert np.all(np.linalg.norm(diff, axis=1) > 0.0), "another seed repeated a mocap frame exactly"
    assert np.all(diff.std(axis=0) > 0.7 * np.sqrt(2.0) * sigma)  # two independent draws, at least
    sensors_a, sensors_c = a.log.payloads("robot/sensors"), c.log.payloads("robot/sensors")
    assert sum(x != y for x, y in zip(sensors_a, sensors_c, strict=True)) == len(sensors_a)


# --- one tick of command delay (scenario.command_delay_ticks = 1, the pipelined lockstep) ------------------

DELAY_DURATION_S = 5.0


@pytest.fixture(scope="module")
def delayed_run(tmp_path_factory):
    sc = load(
        "inspection_2020_short",
        scenario__duration_s=DELAY_DURATION_S,
        reference__pattern="none",
        scenario__command_delay_ticks=1,
    )
    return launch(sc, tmp_path_factory.mktemp("delayed"))


def test_delayed_loop_applies_each_command_one_tick_later(delayed_run):
    """Truth k+2 carries the thrust of command k (ideal thrusters, f = u/100 F_max): the step out of t_{k+1}
    took command k; the first step had none. Every topic is still complete and gap-free."""
    run = delayed_run
    assert run.outcome.ok and run.outcome.reason == "completed", run.explain()
    for suffix in (*PER_TICK, "mocap/pose"):
        assert run.log.ticks(suffix) == list(range(expected_count(run.resolved, suffix))), suffix
    assert run.log.summary["gaps"] == 0
    f_max = np.array([th.max_thrust_n for th in vehicle.eelume_2020().thrusters])
    command = np.array([m.thruster_command for m in run.log.decoded("driver/command")])
    truth = run.log.decoded("plant/truth")
    thrust = np.array([m.thrust for m in truth])
    np.testing.assert_array_equal(thrust[:2], 0.0)
    assert np.abs(command[:-2]).max() > 1.0
    np.testing.assert_allclose(thrust[2:], command[:-2] / 100.0 * f_max, atol=1e-9)
    torque = np.array([m.joint_torque for m in truth])
    cmd_torque = np.array([m.joint_torque for m in run.log.decoded("driver/command")])
    np.testing.assert_allclose(torque[2:], cmd_torque[:-2], atol=1e-9)


def test_delayed_rig_records_the_delayed_in_process_runs_bytes(delayed_run):
    from ops import inproc

    sc = delayed_run.resolved
    for suffix in ("plant/truth", "controller/desired", "driver/command", "controller/telemetry"):
        assert without_wall_clock(delayed_run.log, suffix) == inproc_payloads(sc, suffix), suffix
    # and the delay is visible: the undelayed loop's joints differ by more than 0.05 deg
    undelayed = inproc.run({**sc, "scenario": {**sc["scenario"], "command_delay_ticks": 0}})
    q = np.array([m.q for m in delayed_run.log.decoded("plant/truth")])
    assert np.degrees(np.abs(q - undelayed.q)).max() > 0.05


def test_the_report_says_the_loop_was_delayed(delayed_run, run, tmp_path):
    """The recorder notes the run's scenario in the MCAP; the analysis and the report name the delay (and say
    nothing of one for the undelayed run)."""
    from ops import analysis, report

    shown = {}
    for name, r in (("delayed", delayed_run), ("plain", run)):
        log = analysis.read_mcap(r.run_dir / "run.mcap")
        m = analysis.compute_metrics(log)
        md = report.write_report(log, m, tmp_path / name).read_text()
        shown[name] = (m["run"]["scenario"], md)
    assert shown["delayed"][0]["command_delay_ticks"] == "1" and shown["delayed"][0]["mode"] == "lockstep"
    assert "command delay 1 tick(s)" in shown["delayed"][1]
    assert "command delay 1 tick(s)" in report.terminal_summary(
        analysis.compute_metrics(analysis.read_mcap(delayed_run.run_dir / "run.mcap"))
    )
    assert shown["plain"][0]["command_delay_ticks"] == "0" and "command delay" not in shown["plain"][1]
