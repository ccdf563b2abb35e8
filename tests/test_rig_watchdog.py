"""The driver's watchdog end to end (issue 4): the rig in real time, lab profile (the slightly heavy robot
needs thrust to hold its depth), the controller killed with SIGKILL mid-run while everything else keeps
running; the thruster driver commands zero thrust within 100 ms of the kill, flagged as the watchdog's doing
and keeps it zero to the end of the run; the trip latches: the driver disarms (until the operator re-arms).

The scenario's watchdog timeout is 50 ms: the driver zeroes thrust when the last desired command is older than
the timeout, checked on its own 100 Hz ticks, so the zero command comes at most timeout + one driver period
(+ the bus) after the controller's last message: 50 + 10 ms + a few ms, inside the issue's 100 ms. (With the
scenarios' 0.1 s, the bound would be ~110 ms after the last message.)"""

from __future__ import annotations

import time

import numpy as np
import pytest
from rig_helpers import ManualRig, load

from bus.clock import base_ns

pytestmark = pytest.mark.slow

WATCHDOG_S = 0.05
DURATION_S = 4.0
KILL_AT_S = 2.0
BOUND_S = 0.1


def test_killing_the_controller_zeroes_thrust_within_100_ms(tmp_path):
    sc = load("inspection_2020_short", scenario__mode="realtime", scenario__duration_s=DURATION_S,
              plant__profile="lab", mocap__profile="lab", driver__watchdog_timeout_s=WATCHDOG_S)
    with ManualRig(sc, tmp_path) as rig:
        start_ns = rig.start()
        time.sleep(max(0.0, (start_ns - base_ns()) * 1e-9 + KILL_AT_S))
        kill_ns = rig.kill("controller")
        codes = rig.wait()
        log = rig.finish()
    assert codes == {"plant_emulator": 0, "mocap_bridge": 0, "thruster_driver": 0}, codes

    desired = log.decoded("controller/desired")
    commands = log.decoded("driver/command")
    last_desired_ns = max(m.header.stamp_ns for m in desired)
    assert last_desired_ns < kill_ns
    assert (kill_ns - start_ns) * 1e-9 == pytest.approx(KILL_AT_S, abs=0.2)
    before = [m for m in commands if m.header.stamp_ns < last_desired_ns]
    after = [m for m in commands if m.header.stamp_ns > kill_ns]
    assert len(before) > 100 and len(after) > 100  # the driver ran on both sides of the kill
    # before: the controller's commands went through, armed, no watchdog, real thrust (holding depth)
    late_before = before[len(before) // 2:]
    assert all(m.armed and not m.watchdog for m in late_before)
    assert np.median([np.abs(m.thruster_command).max() for m in late_before]) > 1.0
    # after: the first zero-thrust command, from the watchdog, within 100 ms of the kill; latched: disarmed
    first = next(i for i, m in enumerate(after) if m.watchdog)
    zero = after[first]
    assert not zero.armed
    assert np.all(np.array(zero.thruster_command) == 0.0) and np.all(np.array(zero.joint_torque) == 0.0)
    latency_s = (zero.header.stamp_ns - kill_ns) * 1e-9
    assert latency_s < BOUND_S, f"zero thrust {latency_s * 1e3:.1f} ms after the kill"
    # it is the watchdog: not before the last desired is older than the timeout
    assert (zero.header.stamp_ns - last_desired_ns) * 1e-9 >= WATCHDOG_S
    assert zero.desired_age_ns * 1e-9 > WATCHDOG_S
    assert all(not m.watchdog for m in after[:first])
    # ... and zero to the end of the run
    assert all(m.watchdog and not m.armed and not any(m.thruster_command) for m in after[first:])
    trips = [e for e in log.events("info", "thruster_driver") if "watchdog tripped" in e.text]
    assert len(trips) == 1, [e.text for e in log.events("info", "thruster_driver")]
    assert "disarmed until the operator re-arms" in trips[0].text
