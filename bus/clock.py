"""Clocks: one interface, two sources. Pure logic, no Zenoh.

A node's code is the same under both: the runner asks the clock for the next tick, calls ``on_tick(tick, t,
inputs)`` with ``t = tick * period`` and stamps messages with `Clock.stamp_ns`.

- `LockstepClock`: sim time. The plant owns it and advances tick k -> k+1 only when tick k's actuator command
  has arrived; every other node's tick k happens when its gating inputs for k have arrived. The clock itself
  never waits (the runner waits on the gates); stamps are sim time ``k * period_ns``, so a run is a function
  of its inputs and seed only.
- `RealTimeClock`: absolute deadlines ``start_ns + k * period_ns + offset_ns`` on its time source (the runner
  gives it `base_ns`, the run's time base across hosts; the start event carries the common ``start_ns``;
  ``offset_ns`` is the
  node's phase within the period, so that the nodes of a chain wake one after the other instead of at once).
  It sleeps until the deadline, then spins for the last `spin_s`. When a tick's work overruns, the ticks
  whose deadlines have passed are skipped and counted, never queued: the latest due tick runs at once (late),
  so there is no catch-up burst and no drift.
"""

from __future__ import annotations

import math
import os
import struct
import time
from abc import ABC, abstractmethod


def _period_ns(period_s: float) -> int:
    if not isinstance(period_s, int | float) or not math.isfinite(period_s) or period_s <= 0:
        raise ValueError(f"clock period_s must be a positive finite number, got {period_s!r}")
    return round(period_s * 1e9)


def period_s(rate_hz: float) -> float:
    """The period [s] of every Clock of `rate_hz`: a whole number of nanoseconds, so that tick k is at exactly
    ``k * period_s(rate_hz)`` (what `Clock.t` gives); nodes that need the time of another tick use this."""
    return _period_ns(1.0 / rate_hz) * 1e-9


class Clock(ABC):
    """Common interface: `begin(start_ns)`, then `next()` per tick; `t(tick)` and `stamp_ns(tick)`."""

    lockstep: bool

    def __init__(self, period_s: float):
        self.period_ns = _period_ns(period_s)
        self.period_s = self.period_ns * 1e-9
        self.tick = -1
        self.skipped = 0
        self.start_ns = 0

    def t(self, tick: int) -> float:
        """Sim/scheduled time of `tick` [s] since the start: tick * period."""
        return tick * self.period_s

    @abstractmethod
    def begin(self, start_ns: int) -> None:
        """Fix the common start instant (CLOCK_MONOTONIC ns; ignored by lockstep)."""

    @abstractmethod
    def next(self, stop=None) -> int | None:
        """The next tick to run (waiting for it in real time); None if `stop()` became true while waiting."""

    @abstractmethod
    def stamp_ns(self, tick: int) -> int:
        """The header stamp of a message published at `tick`."""

    @abstractmethod
    def now_ns(self) -> int:
        """This clock's current time in the units of `stamp_ns` (for input ages)."""


class LockstepClock(Clock):
    """Sim time in steps of `period_s`; tick k is t_k = k * period. `every` > 1 runs only ticks divisible by
    it (a node whose rate divides the tick rate)."""

    lockstep = True

    def __init__(self, period_s: float, every: int = 1):
        super().__init__(period_s)
        if not isinstance(every, int) or every < 1:
            raise ValueError(f"clock every must be a positive integer, got {every!r}")
        self.every = every

    def begin(self, start_ns: int) -> None:
        self.start_ns = int(start_ns)
        self.tick = -1

    def next(self, stop=None) -> int | None:
        self.tick = self.tick + 1 if self.tick < 0 else self.tick + self.every
        if self.tick % self.every:
            self.tick += self.every - self.tick % self.every
        return self.tick

    def stamp_ns(self, tick: int) -> int:
        return tick * self.period_ns

    def now_ns(self) -> int:
        return max(self.tick, 0) * self.period_ns


class RealTimeClock(Clock):
    """Absolute deadlines on CLOCK_MONOTONIC: tick k is due at start_ns + k * period_ns + offset_ns."""

    lockstep = False

    def __init__(
        self,
        period_s: float,
        spin_s: float = 0.0002,
        poll_s: float = 0.05,
        monotonic_ns=time.monotonic_ns,
        sleep=time.sleep,
        offset_s: float = 0.0,
    ):
        super().__init__(period_s)
        if not math.isfinite(spin_s) or spin_s < 0:
            raise ValueError(f"clock spin_s must be >= 0, got {spin_s!r}")
        if (
            not isinstance(offset_s, int | float)
            or not math.isfinite(offset_s)
            or not 0 <= offset_s * 1e9 < self.period_ns
        ):
            raise ValueError(f"clock offset_s must be in [0, period {self.period_s:g} s), got {offset_s!r}")
        self.offset_ns = round(offset_s * 1e9)
        self.spin_ns = round(spin_s * 1e9)
        self.poll_ns = max(round(poll_s * 1e9), 1)
        self._mono = monotonic_ns
        self._sleep = sleep
        self.lateness_ns: list[int] = []

    def begin(self, start_ns: int) -> None:
        self.start_ns = int(start_ns)
        self.tick = -1
        self.skipped = 0
        self.lateness_ns = []

    def deadline_ns(self, tick: int) -> int:
        return self.start_ns + tick * self.period_ns + self.offset_ns

    def next(self, stop=None) -> int | None:
        now = self._mono()
        k = self.tick + 1
        due = (now - self.start_ns - self.offset_ns) // self.period_ns  # latest tick already due
        if due > k:
            self.skipped += due - k
            k = due
        deadline = self.deadline_ns(k)
        while True:
            remaining = deadline - self._mono()
            if remaining <= self.spin_ns:
                break
            if stop is not None and stop():
                return None
            self._sleep(min(remaining - self.spin_ns, self.poll_ns) * 1e-9)
        while self._mono() < deadline:
            pass
        self.lateness_ns.append(self._mono() - deadline)
        self.tick = k
        return k

    def stamp_ns(self, tick: int) -> int:
        return self._mono()

    def now_ns(self) -> int:
        return self._mono()


TIME_OFFSET_ENV = "AIAUV_TIME_OFFSET_NS"
"""Adds this many ns to this process's `base_ns` (rehearses a host whose clock is off: tests, drills)."""
_BASE_OFFSET_NS = time.time_ns() - time.monotonic_ns() + int(os.environ.get(TIME_OFFSET_ENV, "0") or 0)


def base_ns() -> int:
    """The run's time base in real time [ns]: CLOCK_REALTIME, which every host of a run keeps in sync
    (chrony or PTP; the launcher measures each node's offset at start, `estimate_offset`), read as
    CLOCK_MONOTONIC plus the difference of the two taken once when this module is loaded, so that a step of
    the wall clock during a run moves nothing (the slewing that syncs the clocks applies to both). Deadlines,
    header stamps, input ages and the start instant of a real-time run are all on this base."""
    return time.monotonic_ns() + _BASE_OFFSET_NS


def estimate_offset(t0_ns: int, t1_ns: int, t2_ns: int) -> tuple[int, int]:
    """(offset, round trip) [ns] of a remote clock, NTP-style: a probe sent at t0 (local), answered at t1
    (remote), the answer received at t2 (local); offset = t1 - (t0 + t2) / 2, exact when both legs take
    as long, off by at most half the round trip otherwise. ValueError if t2 < t0."""
    if t2_ns < t0_ns:
        raise ValueError(f"clock probe: received at {t2_ns} ns before it was sent at {t0_ns} ns")
    return t1_ns - (t0_ns + t2_ns) // 2, t2_ns - t0_ns


def check_offsets(offsets: dict[str, tuple[int, int]], bound_s: float) -> str:
    """'' when every node's |offset| (minus half its round trip, the estimate's uncertainty) is within
    `bound_s`, else the reason naming the nodes and their offsets."""
    bad = {n: (o, r) for n, (o, r) in offsets.items() if abs(o) - r / 2 > bound_s * 1e9}
    if not bad:
        return ""
    what = ", ".join(
        f"{n} {o * 1e-6:+.3f} ms (round trip {r * 1e-6:.3f} ms)" for n, (o, r) in sorted(bad.items())
    )
    return (
        f"clock offset beyond bus.clock_offset_bound_s = {bound_s * 1e3:g} ms: {what}; sync the hosts' "
        "clocks (chrony or PTP)"
    )


def realtime_scheduling(priority: int) -> tuple[int, str]:
    """Switch the calling thread (and the threads it creates from now on) to SCHED_FIFO at `priority`
    (0: leave the ordinary scheduler). Returns (priority in effect, "" or a note why it was not applied:
    not Linux, or no CAP_SYS_NICE / RLIMIT_RTPRIO)."""
    priority = int(priority)
    if priority <= 0:
        return 0, ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        return 0, f"real-time scheduling not applied (SCHED_FIFO {priority}): {exc}; ordinary scheduling"
    return priority, ""


CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class CpuLatencyRequest:
    """A PM QoS request for the CPUs' wake-up latency, held while the object is open (Linux: the value written
    to /dev/cpu_dma_latency stays in force until that file is closed; the kernel honours the smallest of all
    requests). 0 µs keeps idle CPUs in the polling idle state instead of halting, as real-time test tools do
    (cyclictest by default). Measured here (docs/benchmarks.md "Wake-up cost"): a plant step of 0.35 ms in a
    hot loop took 669-700 µs right after a 1.5 ms blocking wait, and 357-456 µs with the request held (the
    CPU had halted while the process slept). The cost: idle CPUs spin while a run lasts.

    ``CpuLatencyRequest(us)``: us < 0 makes no request. `note` is "" or why the request could not be made
    (not Linux, no permission: the device is root's)."""

    def __init__(self, latency_us: int, device: str = CPU_LATENCY_DEVICE):
        self.latency_us, self.fd, self.note = int(latency_us), None, ""
        if self.latency_us < 0:
            return
        try:
            fd = os.open(device, os.O_WRONLY)
        except OSError as exc:
            self.note = f"CPU wake-up latency request ({self.latency_us} us) not made: {exc}"
            return
        try:
            os.write(fd, struct.pack("i", self.latency_us))
        except OSError as exc:
            os.close(fd)
            self.note = f"CPU wake-up latency request ({self.latency_us} us) not made: {exc}"
            return
        self.fd = fd

    @property
    def held(self) -> bool:
        return self.fd is not None

    def close(self) -> None:
        """Withdraw the request."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
