"""What a node's tick sees and gives, without a bus: `Received` (one decoded input), `Inputs` (on_tick's
argument), and `tick_outputs` (what the runner puts for one tick: on_tick's outputs, then after_tick's). The
runner (`bus.node`) fills these from Zenoh; tests and tools drive a node's logic with them directly."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class Received:
    """One decoded input: the message, its CLOCK_MONOTONIC arrival, and its age at the tick (clock units: sim
    ns in lockstep, wall ns in real time: now - header.stamp_ns)."""

    msg: object
    recv_ns: int
    age_ns: int = 0
    stale: bool = False


class Inputs:
    """What on_tick sees: ``latest[suffix]`` (a `Received` or absent), ``new[suffix]`` (every message received
    since the previous tick, oldest first), `perf`. ``inputs[suffix]`` is the latest message or None."""

    __slots__ = ("latest", "new", "perf", "tick")

    def __init__(self, latest, new, perf, tick):
        self.latest, self.new, self.perf, self.tick = latest, new, perf, tick

    def __getitem__(self, suffix: str):
        r = self.latest.get(suffix)
        return None if r is None else r.msg

    def get(self, suffix: str, default=None):
        r = self.latest.get(suffix)
        return default if r is None else r.msg

    def age_s(self, suffix: str) -> float | None:
        r = self.latest.get(suffix)
        return None if r is None else r.age_ns * 1e-9


def tick_outputs(node, tick: int, t: float, inputs) -> dict:
    """What a runner puts for one tick of `node`, without a bus: on_tick's outputs, then after_tick's (for
    tests and tools that drive a node's logic directly)."""
    out = dict(node.on_tick(tick, t, inputs) or {})
    after = getattr(node, "after_tick", None)
    for suffix, msgs in ((after(tick, t) or {}) if after is not None else {}).items():
        if suffix in out:  # both put on this topic: on_tick's messages first, as the runner puts them
            out[suffix] = [*listed(out[suffix]), *listed(msgs)]
        else:
            out[suffix] = msgs
    return out


def listed(msgs) -> list:
    """A topic's output as a list: one message, or a list or tuple of them."""
    return list(msgs) if isinstance(msgs, list | tuple) else [msgs]
