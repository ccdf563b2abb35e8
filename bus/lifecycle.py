"""Lifecycle on the bus: publishing with headers, liveliness, the start barrier, the passive subscription.

- `Outlet`: per-topic Zenoh publishers (reliable, blocking congestion control, express) that fill each
  message's header (seq per topic from 0, stamp_ns, source) and encode it with `bus.codec`.
- `Liveliness`: the set of node tokens ``aiauv/<run>/alive/<node>`` currently alive, tracked by a liveliness
  subscriber with history (its callback only updates a set under a lock).
- `Control`: the launcher's side: wait for N nodes, publish ``OpsEvent(kind="start", start_ns, nodes)``,
  arm/disarm/stop.
- `PassiveSubscriber`: every sample under ``aiauv/<run>/**`` as (key, payload bytes, receive time ns) from
  Zenoh FIFO channels, never dropped (for the recorder, the monitor, `python -m bus.echo`).

Zenoh callbacks (liveliness only) run on Zenoh's threads: they only update a set, never block or call Zenoh
.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable

import msgspec
import zenoh

from bus import keys
from bus.clock import base_ns, estimate_offset
from bus.codec import encode
from bus.inbox import Waker
from bus.messages import Header, OpsEvent, type_for
from bus.session import BusConfig, open_session

_DELETE = zenoh.SampleKind.DELETE
COMMANDS = ("start", "stop", "arm", "disarm", "fault", "probe")
"""Event kinds that are commands: put on ``ops/control`` (bus.access: ops alone may), obeyed by nodes."""
PASSIVE_CAPACITY = 65536
"""Samples a passive subscriber holds per key expression before Zenoh applies back-pressure."""


def _publisher(session: zenoh.Session, key_expr: str, drop: bool = False) -> zenoh.Publisher:
    return session.declare_publisher(
        key_expr,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
        express=True,
    )


class Outlet:
    """Publishes messages of one source on a run: fills the header, checks the type, encodes, puts.

    `check`: "always" validates every message against its schema before it is sent (`bus.codec.encode`
    with ``check=True``: a bug is reported at the publisher); "first" validates the first message of each
    topic and then only refuses non-finite numbers (the lockstep runner's choice: every subscriber's decoder
    validates anyway, and ≈ 5 µs per message stay off the critical path)."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        source: str,
        suffixes: Iterable[str] = (),
        check: str = "always",
        drop: Iterable[str] = (),
    ):
        if check not in ("always", "first"):
            raise ValueError(f"Outlet check must be 'always' or 'first', got {check!r}")
        self.session, self.run_id, self.source = session, keys.check_run_id(run_id), source
        self.check_all = check == "always"
        self.drop = frozenset(drop)
        """Topics put with congestion control DROP: a peer whose queue is full (a stopped observer) loses the
        message instead of blocking the put (real time: the chain never waits for the recorder or monitor)."""
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._types: dict[str, type] = {}
        self.seq: dict[str, int] = {}
        for s in suffixes:
            self.declare(s)

    def declare(self, suffix: str, tp: type | None = None) -> None:
        if suffix in self._pubs:
            return
        expected = type_for(suffix)
        if tp is not None and tp is not expected:
            raise ValueError(f"topic {suffix!r} carries {expected.__name__}, not {tp.__name__}")
        self._types[suffix] = expected
        self._pubs[suffix] = self._publisher_for(suffix)
        self.seq[suffix] = 0

    def _publisher_for(self, suffix: str):
        """The object whose ``put(bytes)`` sends `suffix` (a Zenoh publisher here; ops.inproc: its wire)."""
        return _publisher(self.session, keys.key(self.run_id, suffix), suffix in self.drop)

    def publish(self, suffix: str, msg: msgspec.Struct, stamp_ns: int) -> bytes:
        """Fill `msg.header` and put it on ``aiauv/<run>/<suffix>``; returns the bytes sent."""
        if suffix not in self._pubs:
            self.declare(suffix)
        if type(msg) is not self._types[suffix]:
            raise ValueError(
                f"topic {suffix!r} carries {self._types[suffix].__name__}, got {type(msg).__name__}"
            )
        seq = self.seq[suffix]
        msg.header = Header(seq=seq, stamp_ns=int(stamp_ns), source=self.source)  # type: ignore[attr-defined]
        data = encode(msg, check=self.check_all or seq == 0)
        self._pubs[suffix].put(data)
        self.seq[suffix] = seq + 1
        return data

    def close(self) -> None:
        for pub in self._pubs.values():
            pub.undeclare()
        self._pubs.clear()


class Liveliness:
    """Names of the nodes of a run whose liveliness tokens are alive now (history included)."""

    def __init__(self, session: zenoh.Session, run_id: str, on_change=None):
        self._lock = threading.Lock()
        self._alive: set[str] = set()
        self._changed = threading.Condition(self._lock)
        self._on_change = on_change
        prefix = keys.run_prefix(run_id) + "/alive/"

        def callback(sample: zenoh.Sample) -> None:
            name = str(sample.key_expr)[len(prefix) :]
            with self._lock:
                if sample.kind == zenoh.SampleKind.PUT:
                    self._alive.add(name)
                else:
                    self._alive.discard(name)
                self._changed.notify_all()
            if self._on_change is not None:
                self._on_change()

        self._sub = session.liveliness().declare_subscriber(keys.alive_all(run_id), callback, history=True)

    def alive(self) -> set[str]:
        with self._lock:
            return set(self._alive)

    def wait(self, predicate, timeout_s: float) -> bool:
        """Wait (at most `timeout_s`) until predicate(alive set) is true; returns whether it became true."""
        end = time.monotonic() + timeout_s
        with self._lock:
            while not predicate(self._alive):
                remaining = end - time.monotonic()
                if remaining <= 0:
                    return False
                self._changed.wait(min(remaining, 0.1))
            return True

    def close(self) -> None:
        self._sub.undeclare()


class PassiveSubscriber:
    """Every sample of a run (or of `key_expr`: one key expression or several), as (key, payload bytes,
    CLOCK_MONOTONIC receive ns), never dropped.

    Samples wait in Zenoh FIFO channels of `capacity` each: no Python code runs on Zenoh's thread, and a full
    channel blocks Zenoh's network thread, hence the publishers' blocking puts (back-pressure, never a loss;
    see `bus.inbox`). `drain()` takes everything waiting (stamped when taken); `get(timeout_s)` the next
    sample, blocking in Zenoh's ``recv()`` (stamped on arrival), interrupted at the timeout by a
    `bus.inbox.Waker`; with several key expressions it polls every `poll_s` instead."""

    def __init__(
        self,
        session: zenoh.Session,
        run_id: str,
        key_expr: str | Iterable[str] | None = None,
        capacity: int = PASSIVE_CAPACITY,
        poll_s: float = 0.0005,
    ):
        exprs = (
            [key_expr or keys.run_all(run_id)]
            if key_expr is None or isinstance(key_expr, str)
            else list(key_expr)
        )
        self._exprs = exprs
        self._subs = [session.declare_subscriber(k, zenoh.handlers.FifoChannel(capacity)) for k in exprs]
        self._waker = Waker(session)
        self.poll_s = float(poll_s)

    def _next(self):
        for sub in self._subs:
            while (s := sub.try_recv()) is not None:
                if s.kind != _DELETE:
                    return str(s.key_expr), s.payload.to_bytes(), time.monotonic_ns()
        return None

    def get(self, timeout_s: float | None = None):
        """The next (key, payload, recv_ns), or None after `timeout_s` with nothing (None: wait for ever)."""
        item = self._next()
        if item is not None or timeout_s is not None and timeout_s <= 0:
            return item
        end = None if timeout_s is None else time.monotonic() + timeout_s
        if len(self._subs) == 1:
            self._waker.arm(self._exprs[0], end)
            try:
                while True:
                    s = self._subs[0].recv()
                    if s.kind != _DELETE:
                        return str(s.key_expr), s.payload.to_bytes(), time.monotonic_ns()
                    if end is not None and time.monotonic() >= end:
                        return None
            finally:
                self._waker.disarm()
        while end is None or time.monotonic() < end:
            time.sleep(self.poll_s)
            item = self._next()
            if item is not None:
                return item
        return None

    def drain(self) -> list:
        out = []
        mono = time.monotonic_ns
        for sub in self._subs:
            while (s := sub.try_recv()) is not None:
                if s.kind != _DELETE:
                    out.append((str(s.key_expr), s.payload.to_bytes(), mono()))
        return out

    def close(self) -> None:
        self._waker.close()
        for sub in self._subs:
            sub.undeclare()


class Control:
    """The launcher's end of a run: its own session, node liveliness, start/stop/arm events.

    >>> with Control("run1", hub_config) as ctl:      # doctest: +SKIP
    ...     ctl.wait_for(["plant", "controller"], timeout_s=10)
    ...     ctl.start(["plant", "controller"])
    """

    def __init__(
        self,
        run_id: str,
        config: BusConfig | None = None,
        session: zenoh.Session | None = None,
        source: str = "ops",
    ):
        self.run_id = keys.check_run_id(run_id)
        self._own = session is None
        self.session = open_session(config, "ops") if session is None else session
        self.outlet = Outlet(self.session, run_id, source, ["ops/control", "ops/events"])
        self.liveliness = Liveliness(self.session, run_id)

    def alive(self) -> set[str]:
        return self.liveliness.alive()

    def wait_for(self, nodes: Iterable[str] | int, timeout_s: float = 30.0) -> set[str]:
        """Wait until the named nodes (or any `nodes` nodes, given an int) are alive; TimeoutError naming the
        missing ones otherwise. Returns the alive set."""
        if isinstance(nodes, int):
            ok = self.liveliness.wait(lambda a: len(a) >= nodes, timeout_s)
            missing = f"{nodes - len(self.alive())} of {nodes} nodes"
        else:
            want = set(nodes)
            ok = self.liveliness.wait(lambda a: want <= a, timeout_s)
            missing = ", ".join(sorted(want - self.alive()))
        if not ok:
            raise TimeoutError(f"run {self.run_id}: not alive after {timeout_s} s: {missing}")
        return self.alive()

    def wait_gone(self, nodes: Iterable[str], timeout_s: float = 10.0) -> bool:
        want = set(nodes)
        return self.liveliness.wait(lambda a: not (want & a), timeout_s)

    def event(self, kind: str, node: str = "", text: str = "", tick: int = 0, **fields) -> OpsEvent:
        """Publish an OpsEvent: a command (`COMMANDS`) on ``ops/control`` and a copy on ``ops/events`` (the
        log); any other kind on ``ops/events`` only."""
        msg = OpsEvent(kind=kind, node=node, text=text, tick=tick, **fields)
        now = base_ns()
        if kind in COMMANDS:
            self.outlet.publish("ops/control", msg, now)
            msg = OpsEvent(kind=kind, node=node, text=text, tick=tick, **fields)
        self.outlet.publish("ops/events", msg, now)
        return msg

    def start(self, nodes: Iterable[str] = (), delay_s: float = 0.1) -> int:
        """Publish the start event; every node's real-time clock counts from the returned instant (on the time
        base, bus.clock.base_ns), `delay_s` from now (so that every node gets the event before its first
        deadline)."""
        start_ns = base_ns() + round(delay_s * 1e9)
        self.event("start", start_ns=start_ns, nodes=sorted(nodes))
        return start_ns

    def probe(
        self, nodes: Iterable[str], rounds: int = 5, timeout_s: float = 2.0
    ) -> dict[str, tuple[int, int]]:
        """Each node's clock offset to this process's `bus.clock.base_ns` [ns] and its round trip, NTP-style
        (`bus.clock.estimate_offset`), the sample of least round trip of `rounds` probes (``ops/control``
        kind "probe"; a runner answers on ``ops/events`` at once). Nodes that never answer are left out."""
        import msgspec

        want = set(nodes)
        dec = msgspec.json.Decoder(OpsEvent)
        got: list[tuple[bytes, int]] = []
        lock = threading.Lock()

        def on_reply(sample: zenoh.Sample) -> None:
            t2 = base_ns()
            with lock:
                got.append((sample.payload.to_bytes(), t2))

        sub = self.session.declare_subscriber(keys.key(self.run_id, "ops/events"), on_reply)
        best: dict[str, tuple[int, int]] = {}
        try:
            time.sleep(0.05)
            for _ in range(rounds):
                t0 = base_ns()
                self.event("probe", start_ns=t0)
                seen: set[str] = set()
                end = time.monotonic() + timeout_s
                while not want <= seen and time.monotonic() < end:
                    time.sleep(0.002)
                    with lock:
                        items, got[:] = list(got), []
                    for payload, t2 in items:
                        try:
                            ev = dec.decode(payload)
                        except msgspec.DecodeError:
                            continue
                        if ev.kind != "probe" or ev.start_ns != t0 or ev.node not in want:
                            continue
                        seen.add(ev.node)
                        est = estimate_offset(t0, ev.header.stamp_ns, t2)
                        if ev.node not in best or est[1] < best[ev.node][1]:
                            best[ev.node] = est
        finally:
            sub.undeclare()
        return best

    def stop(self, node: str = "", text: str = "") -> None:
        """Ask one node (or every node, node="") to stop cleanly."""
        self.event("stop", node=node, text=text)

    def arm(self, node: str = "", tick: int = 0) -> None:
        self.event("arm", node=node, tick=tick)

    def disarm(self, node: str = "", tick: int = 0) -> None:
        self.event("disarm", node=node, tick=tick)

    def close(self) -> None:
        self.liveliness.close()
        self.outlet.close()
        if self._own:
            self.session.close()

    def __enter__(self) -> Control:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def wait_for_nodes(control: Control, nodes: Iterable[str] | int, timeout_s: float = 30.0) -> set[str]:
    """Functional form of `Control.wait_for`."""
    return control.wait_for(nodes, timeout_s)


def start_run(control: Control, nodes: Iterable[str], timeout_s: float = 30.0, delay_s: float = 0.1) -> int:
    """The start barrier, launcher side: wait until every node is alive, then publish start."""
    nodes = list(nodes)
    control.wait_for(nodes, timeout_s)
    return control.start(nodes, delay_s)


def stop_run(control: Control, node: str = "") -> None:
    control.stop(node)
