"""The driver's watchdog end to end (issue 4): the rig in real time, lab profile (the slightly heavy robot
needs thrust to hold its depth), the controller killed with SIGKILL mid-run while everything else keeps
running; the thruster driver commands zero thrust after the kill, flagged as the watchdog's doing, not
before the last desired command is older than the timeout; the trip latches (issue 12): from the first trip on
the driver is disarmed, zero thrust and torque to the end of the run. The watchdog flag is set exactly where
the driver saw a stale desired command; a stall before the kill (a busy host) is a trip too, reported, and
latches as early; each trip is said once on ops/events.

The scenario's watchdog timeout is 50 ms: the driver zeroes thrust when the last desired command is older than
the timeout, checked on its own 100 Hz ticks, so on a quiet host the zero command comes about timeout + one
driver period (+ the bus) after the controller's last message: 50 + 10 ms + a few ms, inside the issue's
100 ms. That bound is a timing bar, measured by benchmarks/bench_failover.py."""

from __future__ import annotations

import numpy as np
import pytest
from rig_helpers import ManualRig, load
from waiting import collect

pytestmark = pytest.mark.slow

WATCHDOG_S = 0.05
DURATION_S = 8.0
GOOD_BEFORE_KILL = 100
"""Armed, watchdog-free commands the driver must have sent (seen on the bus) before the test kills."""


def _transitions(commands) -> list[int]:
    """Indices where the watchdog flag goes from clear to set (a trip, as the driver counts them)."""
    flags = [m.watchdog for m in commands]
    return [i for i in range(1, len(flags)) if flags[i] and not flags[i - 1]]


def test_killing_the_controller_zeroes_thrust_by_the_watchdog_after_the_kill(tmp_path):
    sc = load(
        "inspection_2020_short",
        scenario__mode="realtime",
        scenario__duration_s=DURATION_S,
        plant__profile="lab",
        mocap__profile="lab",
        driver__watchdog_timeout_s=WATCHDOG_S,
    )
    with ManualRig(sc, tmp_path) as rig:
        from bus.lifecycle import PassiveSubscriber

        cmds = PassiveSubscriber(rig.ctl.session, rig.run_id, f"aiauv/{rig.run_id}/driver/command")
        start_ns = rig.start()
        # kill once the loop demonstrably runs: the driver has passed on the controller's commands, armed
        collect(
            cmds,
            lambda g: (
                sum(b'"armed":true' in p and b'"watchdog":false' in p for _, p, _ in g) >= GOOD_BEFORE_KILL
            ),
            what=f"{GOOD_BEFORE_KILL} armed commands",
        )
        cmds.close()
        kill_ns = rig.kill("controller")
        codes = rig.wait()
        log = rig.finish()
    assert codes == {"plant_emulator": 0, "mocap_bridge": 0, "thruster_driver": 0}, codes
    assert (kill_ns - start_ns) * 1e-9 < DURATION_S - 1.0, "the kill came too late to see the driver after it"

    desired = log.decoded("controller/desired")
    commands = log.decoded("driver/command")
    last_desired_ns = max(m.header.stamp_ns for m in desired)
    assert last_desired_ns < kill_ns
    before = [m for m in commands if m.header.stamp_ns < kill_ns]
    after = [m for m in commands if m.header.stamp_ns > kill_ns]
    assert len(after) > 50  # the driver ran on both sides of the kill
    # before: the controller's commands went through, armed, real thrust (holding depth); all along the run
    # the watchdog is set on exactly the commands whose desired was older than the timeout
    armed = [m for m in before if m.armed]
    assert sum(not m.watchdog for m in armed) >= GOOD_BEFORE_KILL
    first_fresh = next(i for i, m in enumerate(commands) if m.armed and not m.watchdog)
    run = commands[first_fresh:]
    for m in run:
        assert m.watchdog == (m.desired_age_ns * 1e-9 > WATCHDOG_S + 1e-9), m
    good = [m for m in armed if not m.watchdog]
    assert np.median([np.abs(m.thruster_command).max() for m in good[len(good) // 2 :]]) > 1.0
    # the first trip latches: from it on disarmed, zero thrust and torque, to the end of the run
    first = next(i for i, m in enumerate(run) if m.watchdog)
    zero = run[first]
    assert all(m.armed for m in run[:first])
    assert all(not m.armed and not any(m.thruster_command) and not any(m.joint_torque) for m in run[first:])
    assert zero.desired_age_ns * 1e-9 > WATCHDOG_S  # it is the watchdog's
    # the kill's trip: not before the last desired is older than the timeout, and stale to the end
    tail = [m for m in commands if m.header.stamp_ns > last_desired_ns]
    late = next(i for i, m in enumerate(tail) if m.watchdog)
    assert (tail[late].header.stamp_ns - last_desired_ns) * 1e-9 >= WATCHDOG_S
    assert all(not m.watchdog for m in tail[:late]) and all(m.watchdog for m in tail[late:])
    # the driver said so once per trip (a clear -> set transition of the flag), the first one latched
    trips = [e for e in log.events("info", "thruster_driver") if "watchdog tripped" in e.text]
    assert len(trips) == len(_transitions(run)), [e.text for e in log.events("info", "thruster_driver")]
    assert trips[0].tick == zero.tick and "disarmed until the operator re-arms" in trips[0].text
    # how soon after the kill is a timing bar (issue 4: within 100 ms): benchmarks/bench_failover.py
