"""bus.clock: lockstep ticks and stamps; real time: absolute deadlines (no drift), skipped ticks counted."""

import time

import numpy as np
import pytest

from bus.clock import CPU_LATENCY_DEVICE, CpuLatencyRequest, LockstepClock, RealTimeClock


def test_lockstep_ticks_and_sim_stamps():
    c = LockstepClock(0.01)
    c.begin(123)
    ticks = [c.next() for _ in range(5)]
    assert ticks == [0, 1, 2, 3, 4]
    assert c.stamp_ns(4) == 40_000_000 and c.t(250) == pytest.approx(2.5)
    half = LockstepClock(0.01, every=2)
    half.begin(0)
    assert [half.next() for _ in range(4)] == [0, 2, 4, 6]


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf"), "x"])
def test_bad_period_is_refused(bad):
    with pytest.raises(ValueError, match="period_s"):
        RealTimeClock(bad)
    with pytest.raises(ValueError, match="every"):
        LockstepClock(0.01, every=0)


def test_real_time_deadlines_are_absolute_never_early_and_every_tick_is_run_or_counted():
    """Tick k is due at start + k T whatever happened before it (absolute deadlines: lateness never carries
    over), it never fires before its deadline, the tick returned is the latest one due when next() was called
    (or the next one), and every tick index is either run or counted as skipped. How late the wake-ups are is
    the machine's business (benchmarks/bench_wakeup.py); a busy host may skip ticks here, and says so."""
    period = 0.01
    c = RealTimeClock(period)
    start = time.monotonic_ns() + 20_000_000
    c.begin(start)
    fired = []
    for k_want in range(200):
        before = time.monotonic_ns()
        k = c.next()
        after = time.monotonic_ns()
        fired.append((k, before, after))
        if k_want == 100:
            time.sleep(0.035)  # 3.5 periods of work once: ticks 101..103 are due and past when next() runs
    ticks = np.array([k for k, _, _ in fired])
    before = np.array([b for _, b, _ in fired])
    after = np.array([a for _, _, a in fired])
    deadlines = start + ticks * c.period_ns
    assert all(c.deadline_ns(int(k)) == d for k, d in zip(ticks, deadlines, strict=True))
    assert np.all(np.diff(ticks) >= 1)  # never a tick twice, never backwards
    assert np.all(after >= deadlines)  # never early
    due_at_call = (before - start) // c.period_ns  # the latest tick already due when next() was called
    assert np.all(ticks >= due_at_call)  # not behind: the latest tick due at the call, or a later one
    # the lateness the clock records is its wake-up against the absolute deadline of the tick it returned
    assert len(c.lateness_ns) == len(ticks) and min(c.lateness_ns) >= 0
    assert all(lat <= a - d for lat, a, d in zip(c.lateness_ns, after, deadlines, strict=True))
    # every index up to the last tick returned was either run or skipped, and the stall after tick 100
    # skipped at least the two ticks it covered whole
    assert len(ticks) + c.skipped == ticks[-1] + 1 == c.tick + 1
    assert ticks[101] - ticks[100] >= 3


def test_real_time_skips_and_counts_overrun_ticks_without_bursts():
    """25 ms of work in every 10 ms period: a tick every >= 25 ms (never a catch-up burst of late ticks), at
    most 100 / 2.5 of the 100 ticks run, the rest skipped and counted (a busy host only runs fewer)."""
    period_ns = 10_000_000
    c = RealTimeClock(period_ns * 1e-9)
    start = time.monotonic_ns() + 5_000_000
    c.begin(start)
    ran = []
    while True:
        k = c.next()
        if k >= 100:
            break
        ran.append((k, time.monotonic_ns()))
        time.sleep(0.025)  # 2.5 periods of work
    ticks = [k for k, _ in ran]
    gaps = np.diff([t for _, t in ran])
    # a tick every ~25 ms or more, never two in a row (no catch-up burst), the rest skipped and counted
    assert gaps.min() > 0.9 * 25e6
    assert np.all(np.diff(ticks) >= 2)  # the work covers two deadlines: the next is skipped, every time
    assert 1 <= len(ticks) <= 42
    assert c.skipped == c.tick - len(ticks)  # every tick index up to the last is either run or skipped
    assert c.skipped >= 55 and len(ticks) + c.skipped == c.tick


def test_stop_interrupts_the_wait():
    c = RealTimeClock(10.0)
    c.begin(time.monotonic_ns())
    assert c.next() == 0
    t0 = time.monotonic()
    assert c.next(stop=lambda: time.monotonic() - t0 > 0.1) is None
    assert time.monotonic() - t0 < 5.0  # long before the 10 s deadline: the stop ended the wait


def test_phase_offset_shifts_every_deadline_within_the_period():
    period_ns, offset_ns = 10_000_000, 3_000_000
    c = RealTimeClock(period_ns * 1e-9, offset_s=offset_ns * 1e-9)
    start = time.monotonic_ns() + 5_000_000
    c.begin(start)
    fired = [(c.next(), time.monotonic_ns()) for _ in range(30)]
    ticks = np.array([k for k, _ in fired])
    late = np.array([t for _, t in fired]) - (start + ticks * period_ns + offset_ns)
    assert np.all(np.diff(ticks) >= 1) and late.min() >= 0  # never before start + k T + offset
    assert c.deadline_ns(7) == start + 7 * period_ns + offset_ns
    assert len(ticks) + c.skipped == ticks[-1] + 1
    # overrun: the skipped-tick count is against the shifted deadlines too
    skipped = c.skipped
    time.sleep(0.035)
    due_before = (time.monotonic_ns() - start - offset_ns) // period_ns
    k = c.next()
    due_after = (time.monotonic_ns() - start - offset_ns) // period_ns
    assert due_before <= k <= due_after + 1 and c.skipped - skipped == k - ticks[-1] - 1 >= 2


@pytest.mark.parametrize("bad", [-0.001, 0.01, 0.02, float("nan")])
def test_offset_outside_the_period_is_refused(bad):
    with pytest.raises(ValueError, match="offset_s"):
        RealTimeClock(0.01, offset_s=bad)


def test_realtime_scheduling_applies_fifo_where_permitted():
    import os
    import threading

    from bus.clock import realtime_scheduling

    assert realtime_scheduling(0) == (0, "")
    out = {}

    def worker():  # a thread of its own: the policy is per thread, and this one ends with the test
        out["result"] = realtime_scheduling(7)
        out["policy"] = os.sched_getscheduler(0)
        out["priority"] = os.sched_getparam(0).sched_priority

    th = threading.Thread(target=worker)
    th.start()
    th.join()
    if os.geteuid() == 0:
        assert out["result"] == (7, "") and out["policy"] == os.SCHED_FIFO and out["priority"] == 7
    else:
        assert out["result"][0] == 0 and "not applied" in out["result"][1]
        assert out["policy"] == os.SCHED_OTHER


def _cpu_latency_now() -> int:
    import os
    import struct

    fd = os.open(CPU_LATENCY_DEVICE, os.O_RDONLY)
    try:
        return struct.unpack("i", os.read(fd, 4))[0]
    finally:
        os.close(fd)


def test_cpu_latency_request_is_held_until_closed(tmp_path):
    import os

    none = CpuLatencyRequest(-1)
    assert not none.held and none.note == ""
    missing = CpuLatencyRequest(0, device=str(tmp_path / "no-such-device"))
    assert not missing.held and "not made" in missing.note and "no-such-device" in missing.note
    refused = CpuLatencyRequest(0, device=str(tmp_path))  # a directory: the open for writing fails
    assert not refused.held and "not made" in refused.note
    if not os.access(CPU_LATENCY_DEVICE, os.W_OK):
        pytest.skip(f"{CPU_LATENCY_DEVICE} is not writable here (root's)")
    req = CpuLatencyRequest(0)
    try:
        assert req.held and req.note == ""
        assert _cpu_latency_now() == 0  # the kernel's effective target while the request is held
    finally:
        req.close()
    assert not req.held and req.fd is None  # withdrawn (the effective value then depends on other holders)
    req.close()  # closing twice is harmless


def test_period_is_whole_nanoseconds_and_tick_times_match_the_clocks():
    from bus.clock import period_s

    for hz in (100.0, 300.0, 60.0, 1.0):
        clk = LockstepClock(1.0 / hz)
        assert period_s(hz) == clk.period_s
        assert round(period_s(hz) * 1e9) == round(1e9 / hz)
        assert all(clk.t(k) == k * period_s(hz) for k in (0, 1, 7, 1000, 123457))
    assert period_s(300.0) != 1.0 / 300.0  # 1/300 s is not a whole number of ns: the clock's is 3333333 ns
