"""Waits on events for the tests, never fixed sleeps: a test that needs something to have happened (a remote
subscription to be known, a message to arrive, a counter to reach a value) waits for exactly that, with a
generous timeout, so that it passes on a busy host and fails with a message naming what never came.

- `until(predicate, timeout_s, what)`: poll until `predicate()` is truthy; its value, or AssertionError.
- `subscribed(session, key_expr, timeout_s)`: until `session` sees a subscriber of another session on
  `key_expr` (Zenoh's matching status of a publisher restricted to remote destinations).
- `collect(sub, predicate, timeout_s, what)`: drain a passive subscriber until what it got satisfies
  `predicate`.

Zenoh delivers a put to every subscriber its session knows when the put is routed, so waiting until the
publishing session knows the subscriber is the wait a test needs before it publishes.
"""

from __future__ import annotations

import time

import zenoh

TIMEOUT_S = 30.0
"""Default wait: far beyond what any of these events takes on a quiet machine (milliseconds)."""


def until(predicate, timeout_s: float = TIMEOUT_S, what: str = "the condition", poll_s: float = 0.005):
    """Poll `predicate()` until it returns something truthy (returned); AssertionError after `timeout_s`."""
    end = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= end:
            raise AssertionError(f"{what}: not true after {timeout_s:g} s")
        time.sleep(poll_s)


def subscribed(session: zenoh.Session, key_expr: str, timeout_s: float = TIMEOUT_S) -> None:
    """Wait until `session` knows a subscriber of another session on `key_expr` (then a put from `session`
    on that key reaches it)."""
    probe = session.declare_publisher(key_expr, allowed_destination=zenoh.Locality.REMOTE)
    try:
        until(lambda: probe.matching_status.matching, timeout_s, f"no remote subscriber on {key_expr!r}")
    finally:
        probe.undeclare()


def collect(sub, predicate, timeout_s: float = TIMEOUT_S, what: str = "the samples") -> list:
    """Drain a `bus.lifecycle.PassiveSubscriber` until `predicate(samples so far)` holds; the samples."""
    got: list = []

    def enough():
        got.extend(sub.drain())
        return predicate(got)

    until(enough, timeout_s, what)
    return got
