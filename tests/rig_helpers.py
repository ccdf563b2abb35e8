"""Shared helpers of the rig's end-to-end tests (tests/test_rig_*.py): real processes, real Zenoh on loopback,
real MCAP files.

- `load(name, **overrides)`: a validated scenario (``ops.scenario.load``), overrides as dotted keys written
  with ``__`` (``scenario__duration_s=3.0``).
- `launch(sc, out_dir)`: the run as ``ops run`` makes it (``ops.launcher.run_scenario``: the five processes,
  the start barrier, the stop order), returned as a `Run` with its `Log`.
- `ManualRig`: the same process set (``ops.launcher.plan``) started by hand, for tests that must do what the
  supervisor would not allow (kill the controller and keep the rest running).
- `Log`: one MCAP file read once: messages per topic suffix, decoded messages, per-publisher sequence gaps.
- `tracking_errors(log)`: position and orientation error per tick, truth (``plant/truth``) against the
  controller's reference (``controller/telemetry`` ``position_d``/``quaternion_d``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from bus.clock import base_ns
from bus.messages import TOPICS
from ops import launcher
from ops import scenario as scenarios
from ops.inproc import WALL_CLOCK_FIELDS  # noqa: F401 - the fields two lockstep runs may differ in
from ops.recorder import LoggedMessage, read_messages, read_summary

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
RIG = launcher.RIG
PER_TICK = (
    "clock",
    "plant/truth",
    "robot/sensors",
    "controller/desired",
    "controller/telemetry",
    "driver/command",
)
"""Topics published once per tick at their rate (plus mocap/pose at the mocap rate)."""
RATE_OF = {
    "clock": "controller_hz",
    "plant/truth": "truth_hz",
    "robot/sensors": "sensors_hz",
    "mocap/pose": "mocap_hz",
    "controller/desired": "controller_hz",
    "controller/telemetry": "controller_hz",
    "driver/command": "controller_hz",
}
"""Topic -> the ``[rates]`` field that sets its rate."""


def load(name: str, **overrides) -> scenarios.Scenario:
    """A validated scenario by name or path; keyword ``section__key=value`` overrides ``section.key``."""
    return scenarios.load(name, {k.replace("__", "."): v for k, v in overrides.items()})


class Log:
    """The messages of one MCAP file, in file order, grouped by key suffix (topic ``/<suffix>``); the run id
    from the recorder's summary."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.messages: list[LoggedMessage] = []  # the bus's messages; the /foxglove/* channels in `derived`
        self.summary = read_summary(self.path)
        self.run_ids = {self.summary["run_id"]} if self.summary else set()
        self.by_suffix: dict[str, list[LoggedMessage]] = defaultdict(list)
        self.derived: dict[str, list[LoggedMessage]] = defaultdict(list)
        for m in read_messages(self.path):
            if m.suffix.startswith("foxglove/"):
                self.derived[m.suffix].append(m)
            else:
                self.messages.append(m)
                self.by_suffix[m.suffix].append(m)

    def suffixes(self) -> set[str]:
        return set(self.by_suffix)

    def count(self, suffix: str) -> int:
        return len(self.by_suffix.get(suffix, ()))

    def payloads(self, suffix: str) -> list[bytes]:
        return [m.data for m in self.by_suffix.get(suffix, ())]

    def decoded(self, suffix: str) -> list:
        """The messages of `suffix` decoded as their bus type (strict: unknown fields would raise)."""
        dec = msgspec.json.Decoder(TOPICS[suffix])
        return [dec.decode(m.data) for m in self.by_suffix.get(suffix, ())]

    def ticks(self, suffix: str) -> list[int]:
        return [msg.tick for msg in self.decoded(suffix)]

    def seq_gaps(self, suffix: str) -> dict[str, list[int]]:
        """Per source: the header.seq values missing between 0 and the last seen (empty lists: no gap)."""
        seen: dict[str, list[int]] = defaultdict(list)
        for msg in self.decoded(suffix):
            seen[msg.header.source].append(msg.header.seq)
        return {src: sorted(set(range(max(s) + 1)) - set(s)) for src, s in seen.items()}

    def events(self, kind: str | None = None, node: str | None = None) -> list:
        return [
            e
            for e in self.decoded("ops/events")
            if (kind is None or e.kind == kind) and (node is None or e.node == node)
        ]

    def perf(self, node: str) -> dict | None:
        """A node's runner perf counters (its last kind=info event whose text is a JSON object)."""
        for e in reversed(self.events("info", node)):
            if e.text.startswith("{"):
                return json.loads(e.text)
        return None


@dataclass
class Run:
    outcome: launcher.Outcome
    run_dir: Path
    log: Log
    wall_s: float

    @property
    def resolved(self) -> dict:
        return json.loads((self.run_dir / "scenario.json").read_text())

    def node_log(self, name: str) -> str:
        path = self.run_dir / "logs" / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def explain(self) -> str:
        """The outcome and the tail of every node's log (for assertion messages)."""
        tails = "\n".join(
            f"--- {p.name}\n{p.read_text(errors='replace')[-1500:]}"
            for p in sorted((self.run_dir / "logs").glob("*.log"))
        )
        return f"{self.outcome}\n{tails}"


def launch(sc: scenarios.Scenario, out_dir: Path) -> Run:
    """Run `sc` as ``ops run`` does (without the report); the run directory and its MCAP log."""
    t0 = time.monotonic()
    outcome, run_dir = launcher.run_scenario(sc, Path(out_dir), progress=False)
    wall = time.monotonic() - t0
    mcap = run_dir / launcher.MCAP_NAME
    assert mcap.exists(), f"no MCAP log in {run_dir}: {outcome}"
    return Run(outcome, run_dir, Log(mcap), wall)


def expected_count(resolved: dict, suffix: str) -> int:
    """Messages of a per-tick or mocap topic in a lockstep run of duration T: ticks 0..T*tick_hz whose time
    falls on the topic's rate."""
    rates = resolved["rates"]
    ticks = round(resolved["scenario"]["duration_s"] * rates["controller_hz"])
    every = round(rates["controller_hz"] / rates[RATE_OF[suffix]])
    return ticks // every + 1


def quaternion_angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle of the rotation between unit quaternions [x, y, z, w], row-wise, in degrees (sign-free)."""
    dot = np.abs(np.sum(np.asarray(qa) * np.asarray(qb), axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, -1.0, 1.0)))


def tracking_errors(log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], position error [m], orientation error [deg]) per tick present in both truth and telemetry:
    the true base-link pose against the controller's reference of the same tick."""
    truth = {m.tick: m for m in log.decoded("plant/truth")}
    tel = {m.tick: m for m in log.decoded("controller/telemetry")}
    ticks = sorted(set(truth) & set(tel))
    period = 1.0 / log_rate(log)
    p = np.array([truth[k].position for k in ticks])
    pd = np.array([tel[k].position_d for k in ticks])
    q = np.array([truth[k].quaternion for k in ticks])
    qd = np.array([tel[k].quaternion_d for k in ticks])
    return np.array(ticks) * period, np.linalg.norm(p - pd, axis=1), quaternion_angle_deg(q, qd)


def log_rate(log: Log) -> float:
    """The tick rate of a lockstep log, from its clock messages (sim_ns per tick)."""
    clocks = log.decoded("clock")
    k = clocks[-1].tick - clocks[0].tick
    return k / ((clocks[-1].sim_ns - clocks[0].sim_ns) * 1e-9)


class ManualRig:
    """The process set of ``ops run`` (``ops.launcher.plan``: the four rig processes and the recorder),
    started by hand with the launcher's bus layout (the test's `Control` is the hub every node connects to).

    >>> with ManualRig(sc, tmp_path) as rig:          # doctest: +SKIP
    ...     rig.start(); rig.kill("controller"); rig.wait(); log = rig.finish()
    """

    def __init__(self, sc: scenarios.Scenario, out_dir: Path):
        from bus.lifecycle import Control
        from bus.session import env_for, launcher_configs

        self.run_id = launcher.new_run_id(sc.name)
        self.run_dir = Path(out_dir) / self.run_id
        self.resolved = sc.write(self.run_dir)
        self.specs = launcher.plan(self.run_id, self.run_dir, self.resolved)
        hub, node_cfg = launcher_configs()
        self.env = {**os.environ, **env_for(node_cfg), "PYTHONUNBUFFERED": "1"}
        self.ctl = Control(self.run_id, hub)
        self.procs: dict[str, subprocess.Popen] = {}
        self.killed_ns: dict[str, int] = {}
        self._closed = False
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        for spec in self.specs:
            with open(self.run_dir / "logs" / f"{spec.name}.log", "wb") as out:
                self.procs[spec.name] = subprocess.Popen(
                    list(spec.argv),
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    env=self.env,
                    start_new_session=True,
                )

    def start(self, timeout_s: float = 60.0) -> int:
        """Wait for every token, settle as the launcher does, publish start, arm the driver."""
        self.ctl.wait_for([s.name for s in self.specs if s.alive_token], timeout_s)
        time.sleep(launcher.SETTLE_S)
        start_ns = self.ctl.start([s.name for s in self.specs if s.alive_token])
        self.ctl.arm("thruster_driver")
        return start_ns

    def kill(self, name: str) -> int:
        """SIGKILL one node's process group; the instant of the kill on the time base (bus.clock.base_ns) [ns]."""
        t = base_ns()
        os.killpg(self.procs[name].pid, signal.SIGKILL)
        self.procs[name].wait(timeout=10)
        self.killed_ns[name] = t
        return t

    def wait(self, names=("plant_emulator", "mocap_bridge", "thruster_driver"), timeout_s: float = 120.0):
        """Wait for the named nodes to end by themselves; their exit codes."""
        end = time.monotonic() + timeout_s
        return {n: self.procs[n].wait(timeout=max(end - time.monotonic(), 0.1)) for n in names}

    def finish(self) -> Log:
        """Stop whatever still runs (recorder last, as the launcher does) and read the log."""
        self.close()
        return Log(self.run_dir / launcher.MCAP_NAME)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for spec in sorted(self.specs, key=lambda s: s.rank):
            proc = self.procs[spec.name]
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=5)
        self.ctl.close()

    def __enter__(self) -> ManualRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
