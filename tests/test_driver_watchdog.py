"""thruster_driver.watchdog: trips on stale commands, says so, re-arms on fresh ones."""

import pytest

from thruster_driver.watchdog import Watchdog


def test_trip_and_rearm_sequence():
    w = Watchdog(0.1)
    assert w.check(None) is True and w.event == ""  # nothing received yet: tripped from the start
    assert w.check(0.0) is False and w.event == "rearmed"
    assert w.check(0.1) is False and w.event == ""  # at the timeout: still fresh
    assert w.check(0.100001) is True and w.event == "tripped" and w.trips == 1
    assert w.check(5.0) is True and w.event == ""  # stays tripped, says so once
    assert w.check(0.01) is False and w.event == "rearmed"
    assert w.check(0.2) is True and w.trips == 2


def test_ages_along_a_stream():
    """Commands every 10 ms, then a 150 ms gap: the watchdog trips exactly when the age passes 100 ms."""
    w = Watchdog(0.1)
    last = 0.0
    tripped_at = None
    for k in range(1, 40):
        t = k * 0.01
        if k < 10 or k > 25:
            last = t
        if w.check(t - last) and tripped_at is None and k > 1:
            tripped_at = t
    assert tripped_at == pytest.approx(0.09 + 0.11)  # last command at 90 ms, first age > 100 ms at 200 ms
    assert not w.tripped and w.trips == 1


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_timeout(bad):
    with pytest.raises(ValueError, match="timeout_s"):
        Watchdog(bad)


def test_bad_age():
    with pytest.raises(ValueError, match="age_s"):
        Watchdog(1.0).check(float("nan"))
