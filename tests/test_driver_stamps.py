"""A desired command stamped in the future is invalid (issue 11): rejected and counted, so it cannot make the
watchdog think commands are fresh; the logic alone, and a real `python -m thruster_driver` in real time with
the test playing a controller whose clock runs ahead."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_driver_node import NAME, Rig, desired, scenario

from bus.clock import base_ns
from thruster_driver.config import DriverConfig
from thruster_driver.driver import Driver


def _driver():
    return Driver(DriverConfig(watchdog_timeout_s=0.1, armed_on_start=True), 12, 8)


def test_a_future_stamp_is_rejected_and_the_watchdog_still_trips():
    d = _driver()
    assert d.accept(0.0, [6.0] * 12, [0.0] * 8, [0.0] * 8, now=0.0)
    assert d.step(0.05)[3] is False  # fresh
    for k in range(6, 30):  # every 10 ms a command stamped 5 s ahead
        now = k * 0.01
        assert not d.accept(now + 5.0, [6.0] * 12, [0.0] * 8, [0.0] * 8, now=now)
        command, _, _, stale, age, _ = d.step(now)
        if now > 0.1 + 1e-6:
            assert stale and command == [0.0] * 12 and age == pytest.approx(now)
    assert d.rejected == 24 and "in the future" in d.last_rejection
    assert d.accept(0.3, [6.0] * 12, [0.0] * 8, [0.0] * 8, now=0.3)  # the present is fine again
    assert d.step(0.3)[3] is False


def test_stamps_at_now_within_rounding_are_accepted():
    d = _driver()
    assert d.accept(0.07 + 5e-7, [1.0] * 12, [0.0] * 8, [0.0] * 8, now=0.07)
    assert d.accept(0.07, [1.0] * 12, [0.0] * 8, [0.0] * 8)  # no now given: as before


@pytest.mark.slow
def test_realtime_driver_rejects_commands_from_the_future_and_keeps_thrust_zero(tmp_path):
    rig = Rig(
        tmp_path,
        scenario(tmp_path, mode="realtime", duration_s=1.0, armed_on_start=True, watchdog_timeout_s=0.1),
    )
    try:
        start_ns = rig.ctl.start([NAME], delay_s=0.2)
        while base_ns() < start_ns:  # the start instant is on the time base (CLOCK_REALTIME)
            time.sleep(0.001)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < 0.8:
            ahead_ns = 0 if time.monotonic() - t0 < 0.3 else 2_000_000_000  # from 0.3 s on: 2 s ahead
            rig.out.publish("controller/desired", desired(k, np.full(12, 6.0)), base_ns() + ahead_ns)
            k += 1
            time.sleep(0.01)
        assert rig.proc.wait(timeout=10) == 0, rig.text()
        rig.pump(0.3)
    finally:
        rig.close()
    c = [rig.commands[k] for k in sorted(rig.commands)]
    t = np.array([(x.header.stamp_ns - start_ns) * 1e-9 for x in c])
    wd = np.array([x.watchdog for x in c])
    assert not wd[(t > 0.1) & (t < 0.3)].any()  # present-stamped commands: live
    late = t > 0.3 + 0.1 + 0.05
    assert late.any() and wd[late].all()  # only future-stamped ones after 0.3 s: the watchdog tripped
    assert all(x.thruster_command == [0.0] * 12 for x, w in zip(c, wd, strict=True) if w)
    assert any("in the future" in e.text for e in rig.events), [e.text for e in rig.events]
