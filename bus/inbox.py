"""The receive side of a node: Zenoh's own FIFO channels, read on the node's thread.

Each data subscription is ``declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))``: Zenoh's
network thread pushes the sample into a Rust channel and runs no Python code (no GIL, no extra thread); the
node thread takes samples off with ``try_recv()`` (`poll`) or blocks in ``recv()`` on the one channel it is
waiting for (`wait`). Before this, every sample ran a Python callback on a thread of zenoh-python's own
(Zenoh thread -> channel -> callback thread, GIL -> ``queue.SimpleQueue`` -> node thread, GIL): two thread
wake-ups and two GIL hand-overs per sample instead of one wake-up (docs/benchmarks.md "Bus receive path").

``ops/events`` (rare: start, stop, arm, faults) still arrives through a callback into `events`, because a
stop event must be able to interrupt a blocked wait: the callback enqueues, then calls `wake`.

Waking a blocked ``recv()``: zenoh-python's ``recv()`` has no timeout (it blocks, checking for Python
signals every 100 ms), so `wake` puts a DELETE sample on the blocked channel's own key with
``allowed_destination=Locality.SESSION_LOCAL``: it reaches only this session's subscriber (never the wire,
never the recorder), and `wait` returns None for it. `wake` is called by the events callback, by the
runner's signal handler, and by a watchdog thread (every 20 ms) once the wait's deadline has passed.

A full FIFO: Zenoh's FifoChannel is a bounded flume channel whose push *blocks* when it is full (zenoh
``api/handlers/fifo.rs``: "pushing on a FifoChannel that is full will block until a slot is available"),
so the network thread of that link stops reading, TCP's window closes, and the publisher's blocking put
waits: back-pressure, never a lost sample (tested in tests/test_bus_inbox.py with a capacity-4 channel).
"""

from __future__ import annotations

import queue
import threading
import time

import zenoh

FIFO_CAPACITY = 4096
"""Samples per data subscription of a node (lockstep holds a few per tick; real time drains every tick)."""

_DELETE = zenoh.SampleKind.DELETE
_LOCAL = zenoh.Locality.SESSION_LOCAL


class Waker:
    """Interrupts a ``recv()`` blocked on a subscriber of `session`: `wake()` (any thread, or a signal handler
    on the blocked thread) puts a session-local DELETE on the key being waited on; a watchdog thread (every
    20 ms) does it once the wait's deadline has passed. Use: ``arm(key, deadline)``, ``sub.recv()``,
    ``disarm()``, and treat a DELETE sample as "woken"."""

    def __init__(self, session: zenoh.Session):
        self.session = session
        self._blocked: str | None = None
        self._deadline = 0.0
        self._closed = False
        self._thread: threading.Thread | None = None

    def arm(self, key: str, deadline: float | None) -> None:
        """The calling thread is about to block on `key` until `deadline` (time.monotonic()); None: for ever."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._watch, name="bus-waker", daemon=True)
            self._thread.start()
        self._deadline = float("inf") if deadline is None else deadline
        self._blocked = key

    def disarm(self) -> None:
        self._blocked = None

    def wake(self) -> None:
        """Make the blocked recv return (a no-op when nothing waits)."""
        key = self._blocked
        if key is not None and not self._closed:
            try:
                self.session.delete(key, allowed_destination=_LOCAL)
            except zenoh.ZError:  # the session is closing
                pass

    def _watch(self) -> None:
        while not self._closed:
            time.sleep(0.02)
            if self._blocked is not None and time.monotonic() >= self._deadline:
                self.wake()

    def close(self) -> None:
        self._closed = True
        if self._thread is not None:
            self._thread.join(0.5)


class Inbox:
    """Subscriptions ``{suffix: key}`` of one node on `session`; ``events_key`` (optional) through a callback.

    `poll()` -> every waiting (suffix, payload, recv_ns), events first; `wait(suffix, deadline)` blocks on one
    channel until a sample (returned), a wake or the deadline (None); `wake()` from any thread."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: dict[str, str],
        events: tuple[str, str] | None = None,
        capacity: int = FIFO_CAPACITY,
    ):
        self.session = session
        self.events: queue.SimpleQueue = queue.SimpleQueue()
        self._subs = {
            s: session.declare_subscriber(k, zenoh.handlers.FifoChannel(capacity)) for s, k in keys.items()
        }
        self._keys = dict(keys)
        self._items = list(self._subs.items())
        self.waker = Waker(session)
        self._events_sub = None
        if events is not None:
            suffix, key = events
            put, mono = self.events.put, time.monotonic_ns

            def on_event(sample: zenoh.Sample) -> None:
                put((suffix, sample.payload.to_bytes(), mono()))
                self.waker.wake()

            self._events_sub = session.declare_subscriber(key, on_event)

    def poll(self) -> list[tuple[str, bytes, int]]:
        """Everything received so far (events first, then each channel in FIFO order), without blocking."""
        out = []
        get = self.events.get_nowait
        while True:
            try:
                out.append(get())
            except queue.Empty:
                break
        mono = time.monotonic_ns
        for suffix, sub in self._items:
            while (s := sub.try_recv()) is not None:
                if s.kind != _DELETE:
                    out.append((suffix, s.payload.to_bytes(), mono()))
        return out

    def wait(self, suffix: str, deadline: float) -> tuple[str, bytes, int] | None:
        """Block (on the node thread) until `suffix`'s channel has a sample, an event arrives, `wake` is
        called, or time.monotonic() passes `deadline`. Returns the sample or None (then `poll`)."""
        sub = self._subs.get(suffix)
        if sub is None:  # not a FIFO subscription (ops/events): wait on the events queue
            try:
                return self.events.get(timeout=max(0.0, min(deadline - time.monotonic(), 0.1)))
            except queue.Empty:
                return None
        self.waker.arm(self._keys[suffix], deadline)
        try:
            if not self.events.empty() or time.monotonic() >= deadline:
                return None
            s = sub.recv()
        finally:
            self.waker.disarm()
        if s.kind == _DELETE:
            return None
        return suffix, s.payload.to_bytes(), time.monotonic_ns()

    def wake(self) -> None:
        """Make a blocked `wait` return (from any thread; a no-op when nothing waits)."""
        self.waker.wake()

    def close(self) -> None:
        self.waker.close()
        for sub in self._subs.values():
            sub.undeclare()
        if self._events_sub is not None:
            self._events_sub.undeclare()
