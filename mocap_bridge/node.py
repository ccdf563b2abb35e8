"""The mocap bridge process: `plant/truth` → `mocap/pose` through `model.MocapModel`.

``python -m mocap_bridge --scenario RESOLVED.json --run-id ID`` reads ``[mocap]`` (rate_hz is filled from
``[rates] mocap_hz`` by ops), ``[rates]`` (controller_hz = the tick, truth_hz), ``[scenario]`` (mode,
duration_s, seed), ``[faults]`` and ``[bus]``.

Lockstep: gates on ("plant/truth", 0) (every truth tick that falls on a frame tick); at each frame tick k it
feeds every truth received since the last frame to the model and publishes the frame delivered at t_k.
When truth comes every tick and the configured latency (the minimum delay: jitter only adds) is more than one
tick period T (by at least 1 ns), it gates on ("plant/truth", -1) instead and feeds only truths up to tick
k - 1: the frame delivered at t_k was exposed at e = t_k - latency - jitter < t_{k-1}, so truths up to k - 1
already bracket e and truth k cannot change the frame (tick 0 still waits for truth 0: every exposure before
t_0 holds the first truth). The bridge then computes frame k while the plant steps
from t_{k-1} to t_k, and the mocap hop leaves the lockstep critical path; frames are bit-identical to the
gate-0 ones (tested), so the run stays deterministic. (The 1 ns margin: an exposure exactly one period back,
t_k - T in floating point, lands just after t_{k-1} for ~2 % of the ticks, where truth k would matter.)
`after_tick` (bus.node: run once the pose is on the wire) draws the model's next batch of random numbers
when it is due, so no on_tick pays for it. Truth must come at a rate that divides the tick
(`bus.process.every`, ValueError naming ``rates.truth_hz``).
Times: sim time (stamps are k·period). Real time: the node ticks at the mocap rate on its own clock; truth
times are their publish stamps and the frame is the one delivered now, both relative to the run's start
instant; `sample_ns` is then CLOCK_MONOTONIC like every stamp.

Faults: ``[[faults.events]]`` of kind "mocap_blackout" are applied here, in sim time, from the scenario
itself (deterministic, unlike the launcher's wall-timed announcement): frames delivered in
[at_s, at_s + duration_s) are invalid with reason "dropout" (duration 0: to the end; `bus.process.in_window`).
The model's seed is derived from ``scenario.seed`` and this node's name.
"""

from __future__ import annotations

import sys
import zlib

import numpy as np

from bus import process
from bus.clock import base_ns
from bus.messages import MocapPose, Truth

from .config import MocapConfig
from .model import MocapModel

NAME = "mocap_bridge"


def node_seed(seed: int, name: str = NAME) -> np.random.SeedSequence:
    """This node's stream of the run's master seed."""
    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])


class MocapNode:
    name = NAME
    subscriptions = {"plant/truth": Truth}
    publications = {"mocap/pose": MocapPose}

    def __init__(
        self,
        config: MocapConfig,
        seed,
        lockstep: bool = True,
        truth_every: int = 1,
        blackouts: tuple[tuple[float, float], ...] = (),
        tick_hz: float | None = None,
        faults: tuple[dict, ...] = (),
    ):
        self.model = MocapModel(config, seed)
        # mocap_outliers / mocap_frozen over their window of sim time; the outliers' directions are seeded
        self.faults = tuple(f for f in faults if f.get("kind") in ("mocap_outliers", "mocap_frozen"))
        self.fault_rng = np.random.default_rng(
            np.random.SeedSequence(
                seed.entropy if isinstance(seed, np.random.SeedSequence) else seed, spawn_key=(7,)
            )
        )
        self._last_valid: tuple[list, list] | None = None
        self.rate_hz = config.rate_hz
        self.lockstep = lockstep
        period = 1.0 / (config.rate_hz if tick_hz is None else float(tick_hz))
        # lag 1: frame k from truths up to k - 1 (module docstring); 0: up to k
        self.lag = int(lockstep and int(truth_every) == 1 and config.latency_s >= period + 1e-9)
        self.gates = [("plant/truth", -self.lag, int(truth_every))]
        if self.lag:  # ... and tick 0 waits for truth 0 (j = 0 is the only multiple of `every` it reaches)
            self.gates.append(("plant/truth", 0, 2**62))
        self._pending: list = []  # truths received ahead of the lag (fed at a later tick)
        self.blackouts = tuple(blackouts)
        self.start_ns = 0
        self.published = 0
        self.invalid: dict[str, int] = {}

    def on_start(self, start_ns: int) -> None:
        self.start_ns = 0 if self.lockstep else int(start_ns)

    def _seconds(self, stamp_ns: int) -> float:
        return (stamp_ns - self.start_ns) * 1e-9

    def _truths(self, tick: int, inputs) -> list:
        """The truth messages to feed at `tick`, oldest first (with lag 1, those of ticks <= tick - 1)."""
        new = [r.msg for r in inputs.new.get("plant/truth", ())]
        if not self.lag:
            return new
        last = max(tick - 1, 0)  # tick 0: truth 0 (every exposure before t_0 holds the first truth)
        ready = [m for m in self._pending + new if m.tick <= last]
        self._pending = [m for m in self._pending + new if m.tick > last]
        return ready

    def on_tick(self, tick: int, t: float, inputs) -> dict | None:
        model = self.model
        for m in self._truths(tick, inputs):
            t_truth = self._seconds(m.header.stamp_ns)
            last = model.last_truth_t
            if last is not None and t_truth < last:
                continue  # out of order in real time: an older truth than the history's end adds nothing
            model.add_truth(t_truth, m.position, m.quaternion, m.link_position)
        if model.last_truth_t is None:
            return None  # real time, before the first truth: nothing to measure yet
        now = t if self.lockstep else self._seconds(base_ns())
        f = model.frame(now)
        valid, reason = f.valid, f.reason
        if valid and self.blackouts and any(process.in_window(now, a, d) for a, d in self.blackouts):
            valid, reason = False, "dropout"
        if valid:
            position, quaternion = f.position, f.quaternion  # the frame's own lists
            for fault in self.faults:
                if not process.in_window(
                    now, float(fault.get("at_s", 0.0)), float(fault.get("duration_s", 0.0))
                ):
                    continue
                if fault["kind"] == "mocap_frozen" and self._last_valid is not None:
                    position, quaternion = self._last_valid
                elif fault["kind"] == "mocap_outliers":
                    d = self.fault_rng.standard_normal(3)
                    d *= float(fault.get("value", 0.0)) / max(float(np.linalg.norm(d)), 1e-12)
                    position = [float(a + b) for a, b in zip(position, d, strict=True)]
            if not any(
                ft["kind"] == "mocap_frozen"
                and process.in_window(now, float(ft.get("at_s", 0.0)), float(ft.get("duration_s", 0.0)))
                for ft in self.faults
            ):
                self._last_valid = (list(position), list(quaternion))
        else:
            position, quaternion = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
            self.invalid[reason] = self.invalid.get(reason, 0) + 1
        self.published += 1
        sample_ns = int(round(f.sample_t * 1e9)) + self.start_ns
        return {
            "mocap/pose": MocapPose(
                tick=tick,
                frame=f.index,
                sample_ns=sample_ns,
                valid=valid,
                position=position,
                quaternion=quaternion,
                reason=reason,
            )
        }

    def after_tick(self, tick: int, t: float) -> None:
        """Off the critical path (bus.node): draw the model's next batch of random numbers if it is due."""
        self.model.prefetch()


def build(scenario: dict) -> tuple[MocapNode, dict]:
    """The node and the Runner keyword arguments for a resolved scenario."""
    from bus.session import BusConfig

    rates = scenario.get("rates", {})
    tick_hz = float(rates.get("controller_hz", 100.0))
    truth_hz = float(rates.get("truth_hz", tick_hz))
    section = dict(scenario.get("mocap", {}))
    section.setdefault("rate_hz", float(rates.get("mocap_hz", tick_hz)))
    cfg = MocapConfig.from_mapping(section)
    sc = scenario.get("scenario", {})
    mode = sc.get("mode", "lockstep")
    lockstep = mode == "lockstep"
    faults = scenario.get("faults", {}).get("events", ())
    blackouts = tuple(
        (float(f.get("at_s", 0.0)), float(f.get("duration_s", 0.0)))
        for f in faults
        if f.get("kind") == "mocap_blackout"
    )
    truth_every = process.every(tick_hz, truth_hz, "truth_hz")
    node = MocapNode(
        cfg, node_seed(sc.get("seed", 0)), lockstep, truth_every, blackouts, tick_hz, faults=tuple(faults)
    )
    duration = float(sc.get("duration_s", 60.0))
    kwargs = dict(
        mode=mode,
        tick_hz=tick_hz,
        bus=BusConfig.from_mapping(scenario.get("bus")).with_env(),
        duration_ticks=round(duration * (tick_hz if lockstep else cfg.rate_hz)) + 1,
    )
    return node, kwargs


def report(node, runner) -> dict:
    return {"frames": node.published, "invalid": node.invalid}


def main(argv=None) -> int:
    """`python -m ...` (bus.process.main)."""
    return process.main(NAME, __doc__.splitlines()[0], build, report, argv)


__all__ = ["MocapNode", "build", "main", "node_seed"]

if __name__ == "__main__":
    sys.exit(main())
