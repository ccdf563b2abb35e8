"""The node runner (dora-rs-like: a node is a loop over events, docs/ARCHITECTURE.md lockstep).

A node's logic is a plain object that declares, up front:

- ``name``: str; ``rate_hz``: float;
- ``subscriptions``: {suffix: MsgType}; ``publications``: {suffix: MsgType};
- ``gates``: lockstep gates, a list of ``(suffix, tick_offset)`` or ``(suffix, tick_offset, every)``: tick k
  waits for the message of tick ``j = k + tick_offset`` on `suffix` when ``j >= 0`` and ``j % every == 0``
  (e.g. the plant gates on ("driver/command", -1), so tick 0 runs unconditionally);
- ``on_tick(tick, t, inputs) -> {suffix: msg or [msgs]}`` (None for nothing), put in dict order;
- optionally ``after_tick(tick, t) -> {suffix: msg or [msgs]}``, called once on_tick's outputs are on the
  wire: the work of the tick that no node on the lockstep chain waits for (telemetry, outputs nobody gates
  on, precomputation for the next tick), done while the next node computes. Its outputs are put after
  on_tick's, stamped with the same tick;
- optionally ``on_start(start_ns)`` and ``on_stop()``.

The `Runner` owns everything else: the session; subscriptions (Zenoh FIFO channels read on the node's thread,
`bus.inbox`) and decoding
(malformed input is counted and reported once per topic on ops/events, never a crash); headers (seq, stamp_ns,
source); the clock; per-node perf counters; the liveliness token; the start barrier; the stop conditions
(``duration_ticks``, OpsEvent kind="stop", SIGINT/SIGTERM); a clean close. While it runs, a node process
is on SCHED_FIFO (``bus.lockstep_priority`` / ``bus.realtime_priority``) and holds a CPU wake-up latency
request (``bus.cpu_latency_us``, `bus.clock.CpuLatencyRequest`).

In lockstep, a message whose ``tick`` is ahead of the node's tick is held back until the node reaches that
tick, so what on_tick sees depends only on the tick-stamped messages (a run is deterministic given its seed).

Perf counters and the timeline trace (a diagnostic, off unless ``AIAUV_TRACE_DIR`` is set) are in
`bus.perf`; benchmarks/bench_lockstep.py splits the lockstep chain with the trace.
"""

from __future__ import annotations

import gc
import json
import math
import queue
import signal
import sys
import threading
import time

from bus import keys
from bus.clock import Clock, CpuLatencyRequest, LockstepClock, RealTimeClock, base_ns, realtime_scheduling
from bus.codec import DecodeError, decode, peek_tick
from bus.inbox import Inbox
from bus.inputs import Inputs, Received, listed, tick_outputs
from bus.lifecycle import Liveliness, Outlet, PassiveSubscriber
from bus.messages import TOPICS, OpsEvent
from bus.perf import TRACE_COLUMNS, TRACE_ENV, Perf, Timeline
from bus.session import BusConfig, open_session

EXIT_OK, EXIT_ERROR, EXIT_STALL, EXIT_NO_START = 0, 1, 3, 4
CONTROL = "ops/control"
"""The key suffix of the commands a runner obeys (start, stop) and hands to a node that subscribes to it."""


class Stall(RuntimeError):
    pass


class Runner:
    """Runs one node on the bus. `mode` "lockstep" or "realtime"; `tick_hz` the run's tick rate in lockstep
    (default the node's rate; the node's rate must divide it)."""

    def __init__(
        self,
        node,
        run_id: str,
        mode: str = "lockstep",
        *,
        tick_hz: float | None = None,
        bus: BusConfig | None = None,
        duration_ticks: int | None = None,
        wait_start: bool = True,
        max_input_age_s: float | None = None,
        clock: Clock | None = None,
    ):
        self.node, self.run_id, self.name = node, keys.check_run_id(run_id), str(node.name)
        keys.alive_key(run_id, self.name)
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        self.bus = bus or BusConfig().with_env()
        self.duration_ticks, self.wait_start = duration_ticks, wait_start
        self.max_age_ns = None if max_input_age_s is None else round(max_input_age_s * 1e9)
        self.subs = dict(getattr(node, "subscriptions", {}))
        self.pubs = dict(getattr(node, "publications", {}))
        for what, table in (("subscription", self.subs), ("publication", self.pubs)):
            for suffix, tp in table.items():
                if TOPICS.get(suffix) is not tp:
                    raise ValueError(
                        f"node {self.name}: {what} {suffix!r} must carry "
                        f"{TOPICS[suffix].__name__ if suffix in TOPICS else 'a known type'}"
                    )
        self.gates = [self._gate(g) for g in getattr(node, "gates", ())]
        self._topic = {s: keys.key(self.run_id, s) for s in (*self.subs, CONTROL)}  # for DecodeErrors
        rate = float(node.rate_hz)
        if not math.isfinite(rate) or rate <= 0:
            raise ValueError(f"node {self.name}: rate_hz must be positive, got {node.rate_hz!r}")
        if clock is None:
            if mode == "lockstep":
                tick_hz = rate if tick_hz is None else float(tick_hz)
                every = tick_hz / rate
                if abs(every - round(every)) > 1e-9:
                    raise ValueError(f"node {self.name}: rate_hz {rate} must divide the tick rate {tick_hz}")
                clock = LockstepClock(1.0 / tick_hz, every=round(every))
            else:
                phase = float(self.bus.phase_s.get(self.name, 0.0))
                if not 0.0 <= phase < 1.0 / rate:
                    raise ValueError(
                        f"node {self.name}: bus.phase_s.{self.name} = {phase:g} s must be in "
                        f"[0, its period {1.0 / rate:g} s)"
                    )
                clock = RealTimeClock(1.0 / rate, offset_s=phase, monotonic_ns=base_ns)
        self.clock, self.lockstep = clock, clock.lockstep
        self.budget_ns = round(1e9 / rate)
        self.perf = Perf()
        self.latest: dict[str, Received] = {}
        self.new: dict[str, list[Received]] = {s: [] for s in self.subs}
        self.max_tick: dict[str, int] = {}
        self.held: list[tuple[int, str, Received]] = []
        self.reported: set[str] = set()
        self.start_event: OpsEvent | None = None
        self.stop_requested = False
        self.stop_reason = ""
        self.session = None
        self._after = getattr(node, "after_tick", None)
        self.timeline = Timeline.from_env()
        self._gates_met_ns = 0
        self._first_put_ns = 0
        self.notes: list[str] = []
        """Lines reported as ``info`` events once the session is open (e.g. `bus.session.env_report`)."""

    def _gate(self, g):
        suffix, offset, every = (tuple(g) + (1,))[:3]
        if suffix not in self.subs:
            raise ValueError(f"node {self.name}: gate {suffix!r} is not a subscription")
        if not isinstance(offset, int) or not isinstance(every, int) or every < 1:
            raise ValueError(f"node {self.name}: gate {g!r} needs an integer offset and every >= 1")
        return suffix, offset, every

    # --- setup -----------------------------------------------------------------------------------------
    def open(self) -> None:
        """Session, subscriptions, publishers, then the liveliness token (in that order). Data
        topics arrive through Zenoh FIFO channels read on this thread, ops/events through a callback
        (`bus.inbox.Inbox`)."""
        self.session = open_session(self.bus, self.name)
        data = {s: keys.key(self.run_id, s) for s in sorted(self.subs) if s != CONTROL}
        self.inbox = Inbox(self.session, data, (CONTROL, keys.key(self.run_id, CONTROL)))
        self.outlet = Outlet(
            self.session,
            self.run_id,
            self.name,
            [*self.pubs, "ops/events"],
            check="first" if self.lockstep else "always",
            drop=() if self.lockstep else self.pubs,
        )  # real time: never wait for a peer
        self.liveliness = Liveliness(self.session, self.run_id)
        self.token = self.session.liveliness().declare_token(keys.alive_key(self.run_id, self.name))

    def close(self) -> None:
        """Undeclare the token and everything else, close the session."""
        if self.session is None:
            return
        try:
            self.timeline.save(self.name)
        except OSError as exc:  # a diagnostic: never at the cost of a clean close
            print(f"{self.name}: timeline trace not written: {exc}", file=sys.stderr)
        try:
            self.token.undeclare()
            self.liveliness.close()
            self.inbox.close()
            self.outlet.close()
        finally:
            self.session.close()
            self.session = None

    # --- events ------------------------------------------------------------------------------------------
    def event(self, kind: str, text: str = "", tick: int = 0, node: str | None = None) -> None:
        msg = OpsEvent(kind=kind, node=self.name if node is None else node, text=text, tick=max(tick, 0))
        self.outlet.publish("ops/events", msg, base_ns())

    def _ingest(self, item) -> None:
        suffix, payload, recv_ns = item
        tp = OpsEvent if suffix == CONTROL else self.subs[suffix]
        try:
            msg = decode(tp, payload, self._topic[suffix])
        except DecodeError as exc:
            self.perf.malformed += 1
            if suffix not in self.reported:
                self.reported.add(suffix)
                self.event(
                    "info",
                    f"malformed input on {exc.topic}: {exc.reason}"
                    + (f" at {exc.field}" if exc.field else ""),
                )
            tick = peek_tick(payload)
            if tick is not None and suffix in self.subs:
                # The publisher did its tick; its message is unusable. Count the gate as met so lockstep goes
                # on (the node keeps its last good input and its own watchdog/staleness logic decides).
                if self.lockstep and tick > self.clock.tick >= 0 or self.clock.tick < 0:
                    self.held.append((tick, suffix, None))
                else:
                    self._deliver(suffix, None, tick)
            return
        if suffix == CONTROL:  # commands: from ops alone (bus.access), never from ops/events
            if msg.node in ("", self.name):
                if msg.kind == "start" and self.start_event is None:
                    self.start_event = msg
                elif msg.kind == "stop":
                    self.stop_requested, self.stop_reason = True, msg.text or "stop event"
                elif msg.kind == "probe":  # the launcher's clock probe: answer at once, stamped base_ns()
                    self.outlet.publish(
                        "ops/events", OpsEvent(kind="probe", node=self.name, start_ns=msg.start_ns), base_ns()
                    )
            if suffix not in self.subs:
                return
        r = Received(msg, recv_ns)
        tick = getattr(msg, "tick", 0)
        if self.lockstep and tick > self.clock.tick >= 0 or self.clock.tick < 0:
            self.held.append((tick, suffix, r))
        else:
            self._deliver(suffix, r, tick)

    def _deliver(self, suffix: str, r: Received | None, tick: int) -> None:
        if r is not None:  # None: a malformed message that still marks its tick as done
            self.latest[suffix] = r
            self.new[suffix].append(r)
        if tick > self.max_tick.get(suffix, -1):
            self.max_tick[suffix] = tick

    def _release(self, k: int) -> None:
        if self.held:
            keep = []
            for tick, suffix, r in self.held:
                if not self.lockstep or tick <= k:
                    self._deliver(suffix, r, tick)
                else:
                    keep.append((tick, suffix, r))
            self.held = keep

    def _drain(self) -> None:
        for item in self.inbox.poll():
            self._ingest(item)

    def _missing(self, k: int) -> list[tuple[str, int]]:
        out = []
        for suffix, offset, every in self.gates:
            j = k + offset
            if j >= 0 and j % every == 0 and self.max_tick.get(suffix, -1) < j:
                out.append((suffix, j))
        return out

    def _wait_gates(self, k: int) -> None:
        """Block until every gate of tick k is met: on the channel of the first missing gate (the node
        thread sleeps in Zenoh's recv), draining everything else after each sample. Messages held back for
        this tick are released first, so that every topic's `new` list keeps the arrival order."""
        self._release(k)
        self._drain()
        self._release(k)
        missing = self._missing(k)
        if not missing:
            self._gates_met_ns = time.monotonic_ns()
            return
        end = time.monotonic() + self.bus.lockstep_timeout_s
        while missing and not self.stop_requested:
            if time.monotonic() >= end:
                raise Stall(", ".join(f"{s} tick {j}" for s, j in missing))
            item = self.inbox.wait(missing[0][0], end)
            if item is not None:
                self._ingest(item)
            self._drain()
            self._release(k)
            missing = self._missing(k)
        self._gates_met_ns = time.monotonic_ns()

    def _wait_start(self) -> None:
        end = time.monotonic() + self.bus.start_timeout_s
        while self.start_event is None and not self.stop_requested:
            remaining = end - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no start event after {self.bus.start_timeout_s} s")
            try:
                self._ingest(self.inbox.events.get(timeout=min(remaining, 0.1)))
            except queue.Empty:
                pass
        if self.stop_requested:
            return
        want = set(self.start_event.nodes)
        if want and not self.liveliness.wait(lambda a: want <= a, max(end - time.monotonic(), 0.0)):
            raise TimeoutError(f"nodes not visible: {', '.join(sorted(want - self.liveliness.alive()))}")

    # --- the loop ------------------------------------------------------------------------------------------
    def _tick(self, k: int) -> None:
        now = self.clock.now_ns()
        for r in self.latest.values():
            r.age_ns = now - r.msg.header.stamp_ns
            if self.max_age_ns is not None and r.age_ns > self.max_age_ns and not r.stale:
                r.stale = True
                self.perf.stale += 1
        inputs = Inputs(self.latest, self.new, self.perf, k)
        t = self.clock.t(k)
        trace = self.timeline.enabled
        m0 = time.monotonic_ns() if trace else 0
        t0 = time.perf_counter_ns()
        out = self.node.on_tick(k, t, inputs)
        dt = time.perf_counter_ns() - t0
        m1 = time.monotonic_ns() if trace else 0
        self.perf.on_tick_ns.append(dt)
        self.perf.ticks += 1
        self.new = {s: [] for s in self.subs}
        stamp = self.clock.stamp_ns(k)
        self._first_put_ns = 0
        self._publish(out, stamp, "on_tick")
        m2 = time.monotonic_ns() if trace else 0
        first_put = self._first_put_ns or m2  # on_tick's first put (none: the end of its puts)
        if self._after is not None:
            t1 = time.perf_counter_ns()
            late = self._after(k, t)
            dt += time.perf_counter_ns() - t1
            self._publish(late, stamp, "after_tick")
        if trace:
            gates = self._gates_met_ns if self.lockstep else m0
            self.timeline.add(k, gates, m0, m1, first_put, m2, time.monotonic_ns())
        self.perf.compute_ns.append(dt)
        self.perf.last_compute_ns = dt
        if self.lockstep:
            if dt > self.budget_ns:
                self.perf.deadline_misses += 1
        elif self.clock.now_ns() > self.clock.deadline_ns(k + 1):
            self.perf.deadline_misses += 1

    def _publish(self, out: dict | None, stamp: int, where: str) -> None:
        for suffix, msgs in (out or {}).items():
            if suffix not in self.pubs and suffix != "ops/events":
                raise ValueError(f"node {self.name}: {where} returned {suffix!r}, not a declared publication")
            for msg in listed(msgs):
                self.outlet.publish(suffix, msg, stamp)
                if not self._first_put_ns:
                    self._first_put_ns = time.monotonic_ns()

    def loop(self) -> None:
        stop = lambda: self.stop_requested  # noqa: E731
        while not self.stop_requested:
            k = self.clock.next(stop)
            if k is not None and self.duration_ticks is not None and k >= self.duration_ticks:
                # real time may jump past the end: count the ticks skipped before it, not those after
                self.perf.ticks_skipped = self.clock.skipped - (k - self.duration_ticks)
                self.stop_reason = self.stop_reason or "duration"
                break
            if k is None:
                break
            if self.lockstep:
                self._wait_gates(k)
                if self.stop_requested:
                    break
            else:
                self._release(k)  # held before the start: older than anything drained now
                self._drain()
            self._tick(k)
            self.perf.ticks_skipped = self.clock.skipped

    def run(self) -> int:
        """Open, wait for start, loop until a stop condition, close. Returns the process exit code."""
        handlers = {}
        if threading.current_thread() is threading.main_thread():

            def on_signal(signum, frame):
                self.stop_requested, self.stop_reason = True, signal.Signals(signum).name
                inbox = getattr(self, "inbox", None)
                if inbox is not None:
                    inbox.wake()  # a lockstep wait blocked in Zenoh's recv returns

            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, on_signal)
        code = EXIT_OK
        # before the session exists, so that Zenoh's threads inherit the policy
        prio = self.bus.lockstep_priority if self.lockstep else self.bus.realtime_priority
        self.perf.sched_priority, sched_note = realtime_scheduling(prio)
        latency = CpuLatencyRequest(self.bus.cpu_latency_us)
        try:
            self.open()
            for note in (sched_note, latency.note, *self.notes):
                if note:
                    self.event("info", note)
            # Everything alive now (modules, the model, the node) lives for the whole run: freeze it out of
            # the cyclic GC, whose full collections otherwise scan it (~15-20 ms in a node process, a stall
            # of one or two ticks every so often); only what the loop allocates is still collected.
            gc.collect()
            gc.freeze()
            if self.wait_start:
                try:
                    self._wait_start()
                except TimeoutError as exc:
                    self.event("error", str(exc))
                    print(f"{self.name}: {exc}", file=sys.stderr)
                    return EXIT_NO_START
                start_ns = self.start_event.start_ns if self.start_event else base_ns()
            else:
                start_ns = base_ns()
            self.clock.begin(start_ns)
            if hasattr(self.node, "on_start"):
                self.node.on_start(start_ns)
            try:
                self.loop()
            except Stall as exc:
                text = f"waited more than {self.bus.lockstep_timeout_s} s at tick {self.clock.tick} for {exc}"
                self.event("stall", text, self.clock.tick)
                print(f"{self.name}: stall: {text}", file=sys.stderr)
                code = EXIT_STALL
            except Exception as exc:
                self.event("error", f"{type(exc).__name__}: {exc}", self.clock.tick)
                raise
            finally:
                if hasattr(self.node, "on_stop"):
                    self.node.on_stop()
                if self.session is not None:
                    summary = json.dumps(self.perf.summary(), sort_keys=True)
                    self.event("info", summary, max(self.clock.tick, 0))
        finally:
            try:
                self.close()
            finally:
                latency.close()
                for sig, h in handlers.items():
                    signal.signal(sig, h)
        return code


def run_node(node, run_id: str, mode: str = "lockstep", **kwargs) -> None:
    """Run `node` (see `Runner`) and exit the process with the runner's exit code."""
    sys.exit(Runner(node, run_id, mode, **kwargs).run())


__all__ = [
    "TRACE_COLUMNS",
    "TRACE_ENV",
    "Inputs",
    "PassiveSubscriber",
    "Perf",
    "Received",
    "Runner",
    "run_node",
    "tick_outputs",
]
