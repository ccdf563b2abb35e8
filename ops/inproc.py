"""The in-process lockstep transport: the rig's four nodes and the recorder in one process, with no Zenoh.

``ops run ... --transport inproc`` (``scenario.transport = "inproc"``) and the study API `run` use it. The
nodes are the processes' own (``<package>.build(scenario)``: `plant_emulator.node.PlantNode`,
`mocap_bridge.node.MocapNode`, `controller.node.ControllerNode`, `thruster_driver.node.DriverNode`), each on
a `bus.node.Runner` whose session is replaced by an in-process wire (`_Wire`): the same header filling and
codec (`bus.lifecycle.Outlet`, `bus.codec`), the same decoding, holding back and gate logic on the receiving
side (``Runner._ingest`` / ``_release`` / ``_missing``), the same ``on_tick`` then ``after_tick``
(``Runner._tick``). The recorder is `ops.recorder.McapLog` writing the payload bytes as they were put.

Per tick k (docs/ARCHITECTURE.md "Lockstep protocol"), in the chain's order: the plant (its gate: driver
command k-1-d, d = ``scenario.command_delay_ticks``), the mocap bridge (truth k, or k-1 when the latency is
at least a tick), the controller (sensors k and mocap k on the ticks their rates schedule), the driver
(desired k). A node whose rate divides the tick runs on its ticks only. Every node sees exactly what the
Zenoh rig delivers to it, so the recorded payloads are byte-identical to a Zenoh run's of the same scenario
and seed, except the fields measured on the wall clock (`WALL_CLOCK_FIELDS`) and ``ops/events`` (the
launcher's events and the runners' perf counters; tests/test_ops_inproc.py compares two real MCAP files).

Faults (``[[faults.events]]``): mocap blackout, thruster and joint failure are applied by the nodes from the
scenario, as in the Zenoh rig; every fault is announced on ``ops/events`` (kind ``fault``) at the first tick
at or after its time, as the launcher does. ``kill`` of a rig node or the recorder ends the run there, failed,
naming the node as the supervisor does (exit code -9 in status.json). ``pause`` stops the chain for
``duration_s`` of wall time; a pause of a rig node longer than ``bus.lockstep_timeout_s`` fails the run as a
stall reported by the node that waits on it (what the Zenoh rig's nodes do); pausing the recorder or the
monitor only waits. Lockstep only: ``mode = "realtime"`` with this transport is refused by
`ops.scenario_sections.ScenarioSection`. A node that hangs hangs the run (there is no second process to notice
it); Ctrl-C stops it and keeps the log.

Study API::

    res = ops.inproc.run("inspection_2020_short", {"scenario.duration_s": 5.0})   # or a Scenario, a mapping
    res.position_error(), res.k1, res.outcome, res.messages["plant/truth"]

`run` records no MCAP unless given `out_dir`; its arrays come from the messages as they were put.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bus import keys
from bus.lifecycle import Outlet
from bus.messages import OpsEvent
from bus.node import Runner, Stall

CHAIN = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")
"""The rig's nodes in the lockstep chain's order (ops.launcher.RIG)."""
WALL_CLOCK_FIELDS = {"controller/telemetry": ("compute_ns", "deadline_misses")}
"""Fields measured on the wall clock even in lockstep: the only bytes of the recorded data topics in which two
runs of one scenario and seed may differ, whatever their transport (``ops/events`` aside)."""
DOWNSTREAM = {
    "plant_emulator": ("mocap_bridge", "plant/truth"),
    "mocap_bridge": ("controller", "mocap/pose"),
    "controller": ("thruster_driver", "controller/desired"),
    "thruster_driver": ("plant_emulator", "driver/command"),
}
"""Who waits on whom: the node that reports a stall when the one named is paused too long."""


class _Inbox:
    """A node's received samples, (suffix, payload, recv_ns), taken by `poll` (``Runner._drain``)."""

    __slots__ = ("items",)

    def __init__(self):
        self.items: list = []

    def poll(self) -> list:
        items, self.items = self.items, []
        return items

    def wake(self) -> None:
        pass

    def close(self) -> None:
        pass


class _Wire:
    """The in-process bus of one run: a put goes to every subscriber's inbox (Zenoh delivers a session's own
    puts to its own subscribers too: ops/events reach their publisher), to the recorder, and to the tap
    (``tap(suffix, msg)`` with the message as it was put, or None)."""

    def __init__(self, run_id: str, log=None, tap=None):
        self.run_id = run_id
        self.subscribers: dict[str, list[_Inbox]] = {}
        self.log = log
        self.tap = tap
        self.keys: dict[str, str] = {}

    def subscribe(self, inbox: _Inbox, suffixes) -> None:
        for s in suffixes:
            self.subscribers.setdefault(s, []).append(inbox)

    def put(self, suffix: str, data: bytes) -> None:
        now = time.monotonic_ns()
        item = (suffix, data, now)
        for inbox in self.subscribers.get(suffix, ()):
            inbox.items.append(item)
        if self.log is not None:
            key = self.keys.get(suffix)
            if key is None:
                key = self.keys[suffix] = keys.key(self.run_id, suffix)
            self.log.write(key, data, now)


class _Put:
    """What `Outlet` holds per topic in place of a Zenoh publisher."""

    __slots__ = ("wire", "suffix")

    def __init__(self, wire: _Wire, suffix: str):
        self.wire, self.suffix = wire, suffix

    def put(self, data: bytes) -> None:
        self.wire.put(self.suffix, data)

    def undeclare(self) -> None:
        pass


class _Outlet(Outlet):
    """`bus.lifecycle.Outlet` (headers, type check, codec) putting on a `_Wire`; the tap sees the messages."""

    def __init__(self, wire: _Wire, run_id: str, source: str, suffixes=(), check: str = "always"):
        self.wire = wire
        super().__init__(None, run_id, source, suffixes, check)

    def _publisher_for(self, suffix: str):
        return _Put(self.wire, suffix)

    def publish(self, suffix: str, msg, stamp_ns: int) -> bytes:
        data = super().publish(suffix, msg, stamp_ns)
        tap = self.wire.tap
        if tap is not None:
            tap(suffix, msg)
        return data


class _Runner(Runner):
    """A `bus.node.Runner` on the wire: the same delivery and tick logic; the chain's order meets gates."""

    def attach(self, wire: _Wire) -> None:
        self.inbox = _Inbox()
        wire.subscribe(self.inbox, list(self.subs))  # commands arrive on ops/control, as on Zenoh
        self.outlet = _Outlet(wire, self.run_id, self.name, [*self.pubs, "ops/events"], check="first")

    def step(self, k: int) -> None:
        """Tick k of this node (``Runner.loop``'s body in lockstep): deliver what was put, check the gates
        (in-process the chain's order meets them; one it does not is a Stall), on_tick, after_tick."""
        tick = self.clock.next()
        if tick != k:
            raise RuntimeError(f"{self.name}: clock at tick {tick}, the chain at {k}")
        self._release(k)
        self._drain()
        self._release(k)
        missing = self._missing(k)
        if missing:
            raise Stall(", ".join(f"{s} tick {j}" for s, j in missing))
        self._tick(k)
        self.perf.ticks_skipped = self.clock.skipped


@dataclasses.dataclass
class Rig:
    """The four nodes on their runners, the wire, and each package's `report` function."""

    runners: dict[str, _Runner]
    reports: dict[str, Any]
    wire: _Wire
    ops: _Outlet
    ticks: int
    period_s: float


def build(
    resolved: Mapping[str, Any], run_id: str, log=None, tap=None, initial: Mapping[str, Any] | None = None
) -> Rig:
    """The rig of a resolved scenario (``Scenario.resolved()``) on an in-process wire. `initial`: keyword
    arguments of ``Plant.reset`` (position, quaternion, q, zeta) instead of the reference's start (studies
    that start off the reference; the rig has no scenario key for it)."""
    import controller.node
    import mocap_bridge.node
    import plant_emulator.node
    import thruster_driver.node

    resolved = dict(resolved)
    mode = resolved.get("scenario", {}).get("mode", "lockstep")
    if mode != "lockstep":
        raise ValueError(f"scenario.mode: the in-process transport runs lockstep only, got {mode!r}")
    wire = _Wire(keys.check_run_id(run_id), log, tap)
    runners, reports = {}, {}
    ticks = 0
    for name, package in zip(
        CHAIN, (plant_emulator.node, mocap_bridge.node, controller.node, thruster_driver.node), strict=True
    ):
        node, kwargs = package.build(resolved)
        if name == "plant_emulator" and initial is not None:
            node.plant.reset(**dict(initial), t=0.0)
        mode = kwargs.pop("mode")
        r = _Runner(node, run_id, mode, **kwargs)
        r.attach(wire)
        runners[name], reports[name] = r, package.report
        ticks = max(ticks, r.duration_ticks)
    ops = _Outlet(wire, run_id, "ops", ["ops/control", "ops/events"])
    return Rig(runners, reports, wire, ops, ticks, runners["plant_emulator"].clock.period_s)


def _event(rig: Rig, kind: str, node: str = "", text: str = "", tick: int = 0, **fields) -> None:
    """As `bus.lifecycle.Control.event`: a command (`COMMANDS`) on ``ops/control`` and a copy on
    ``ops/events``; any other kind on ``ops/events`` only."""
    from bus.lifecycle import COMMANDS

    now = time.monotonic_ns()
    if kind in COMMANDS:
        rig.ops.publish("ops/control", OpsEvent(kind=kind, node=node, text=text, tick=tick, **fields), now)
    rig.ops.publish("ops/events", OpsEvent(kind=kind, node=node, text=text, tick=tick, **fields), now)


def _fault_text(fault: Any) -> str:
    return json.dumps(dataclasses.asdict(fault) if dataclasses.is_dataclass(fault) else dict(fault))


@dataclasses.dataclass
class Loop:
    """How `loop` ended: an `ops.launcher.Outcome`, the last tick run, the wall and CPU time of the ticks."""

    outcome: Any
    tick: int
    wall_s: float
    cpu_s: float = 0.0


def loop(rig: Rig, faults=(), progress=None, timeout_s: float | None = None) -> Loop:
    """Run the rig from tick 0 to its end (or a fault, an error, Ctrl-C), publishing what the launcher would
    before and during the run (arm before tick 0, start, the fault announcements; `finish` does the end's).
    `faults`: ``ops.scenario.Fault`` events; `progress(k)` is called after every tick if given; `timeout_s`:
    the pause that counts as a stall (default ``bus.lockstep_timeout_s``)."""
    from ops.launcher import Outcome

    out = Outcome()
    faults = sorted(faults, key=lambda f: f.at_s)
    lock_timeout = rig.runners["plant_emulator"].bus.lockstep_timeout_s if timeout_s is None else timeout_s
    order = list(rig.runners.values())
    every = [r.clock.every for r in order]
    _event(rig, "arm", "thruster_driver")  # before start: every runner holds it until its tick 0
    _event(rig, "start", start_ns=time.monotonic_ns(), nodes=sorted([*rig.runners, "recorder"]))
    for r in order:
        r.clock.begin(0)
        if hasattr(r.node, "on_start"):
            r.node.on_start(0)
    # as each node process does (bus.node.Runner.run): what lives for the whole run leaves the cyclic GC
    gc.collect()
    gc.freeze()
    k = -1
    t0, c0 = time.perf_counter(), time.process_time()
    current = ""
    try:
        for k in range(rig.ticks):
            while faults and k * rig.period_s >= faults[0].at_s - 1e-12:
                fault = faults.pop(0)
                _event(rig, "fault", fault.node, _fault_text(fault), k)
                if fault.kind == "kill" and fault.node in (*rig.runners, "recorder"):
                    out.failed_node = fault.node
                    out.reason = (
                        f"{fault.node} killed by SIGKILL (fault at {fault.at_s:g} s; in-process "
                        f"the run ends at tick {k})"
                    )
                    out.exit_codes = {fault.node: -9}
                    break
                if fault.kind == "pause":
                    if fault.node in rig.runners and fault.duration_s > lock_timeout:
                        waiter, suffix = DOWNSTREAM[fault.node]
                        out.failed_node = waiter
                        text = (
                            f"waited more than {lock_timeout:g} s at tick {k} for {suffix} tick {k} "
                            f"({fault.node} paused for {fault.duration_s:g} s)"
                        )
                        rig.runners[waiter].event("stall", text, k)
                        out.reason = f"{waiter} reported stall: {text}"
                        out.exit_codes = {waiter: 3}  # bus.node.EXIT_STALL
                        break
                    if fault.node in (*rig.runners, "recorder", "monitor"):
                        time.sleep(fault.duration_s)
            if out.reason:  # a kill or a stall above
                k -= 1
                break
            for r, n in zip(order, every, strict=True):
                if k % n == 0:
                    current = r.name
                    r.step(k)
            if progress is not None:
                progress(k)
        else:
            out.ok, out.reason = True, "completed"
    except KeyboardInterrupt:
        out.interrupted = True
        out.reason = f"interrupted by the operator (Ctrl-C) at sim time {max(k, 0) * rig.period_s:.2f} s"
        k -= 1
    except Stall as exc:
        r = rig.runners[current]
        text = f"at tick {k}: {exc} was never put (in-process: the chain's order cannot meet this gate)"
        r.event("stall", text, k)
        out.failed_node, out.reason = current, f"{current} reported stall: {text}"
        out.exit_codes = {current: 3}  # bus.node.EXIT_STALL
        k -= 1
    except Exception as exc:  # noqa: BLE001 - a node's error fails the run, named, as in the Zenoh rig
        text = f"{type(exc).__name__}: {exc}"
        if current in rig.runners:
            rig.runners[current].event("error", text, k)
        out.failed_node, out.reason = current, f"{current or 'a node'} reported error: {text}"
        out.exit_codes = {current: 1}
        k -= 1
    finally:
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        gc.unfreeze()
    return Loop(out, k, wall, cpu)


def finish(rig: Rig, result: Loop) -> dict[str, dict]:
    """What each runner and the launcher do at the end: on_stop, the perf counters on ops/events, disarm and
    the monitor's stop. Returns each node's report line (process.main's JSON line)."""
    lines = {}
    for name, r in rig.runners.items():
        if hasattr(r.node, "on_stop"):
            r.node.on_stop()
        r.event("info", json.dumps(r.perf.summary(), sort_keys=True), max(r.clock.tick, 0))
        code = result.outcome.exit_codes.get(name, 0)
        lines[name] = {"node": name, "code": code, "ticks": r.perf.ticks, **rig.reports[name](r.node, r)}
    _event(rig, "disarm", "thruster_driver", result.outcome.reason)
    _event(rig, "stop", "monitor", result.outcome.reason or "run ended")
    return lines


def recorder(run_dir: Path, run_id: str, resolved: Mapping[str, Any]):
    """The run's `ops.recorder.McapLog` at ``run_dir/run.mcap``, with the metadata the recorder process
    writes (``recorder.run``: pid and the scenario's name, mode, seed, duration, command delay), the
    Foxglove channels and the resolved scenario attached."""
    from ops.launcher import MCAP_NAME
    from ops.recorder import McapLog, run_metadata

    meta = run_metadata(resolved)
    from ops.foxglove import FoxgloveScene
    from ops.monitor_scene import geometry_from_scenario

    resolved_file = Path(run_dir) / "scenario.json"
    return McapLog(
        Path(run_dir) / MCAP_NAME,
        run_id,
        metadata={"pid": str(os.getpid()), **meta},
        foxglove=FoxgloveScene(geometry_from_scenario(resolved)),
        scenario=resolved_file.read_bytes() if resolved_file.exists() else None,
    )


def run_in_process(
    scenario: Any,
    run_dir: Path,
    run_id: str,
    *,
    progress: bool = True,
    out=None,
    rerun: str = "off",
    rerun_target: str = "",
):
    """`ops.launcher.run_scenario` for ``transport = "inproc"``: `run_dir` holds the resolved scenario
    already; this writes ``run.mcap``, ``logs/inproc.log`` (each node's report line) and ``status.json`` (the
    launcher's `Outcome`). With `rerun` other than "off", the finished log is sent to Rerun as ``ops replay``
    does (an in-process run has no live bus to attach to). Returns the outcome."""
    from ops.launcher import MCAP_NAME
    from ops.progress import Progress, quaternion_angle

    t_start = time.monotonic()
    out = out or sys.stderr
    run_dir = Path(run_dir)
    (run_dir / "logs").mkdir(parents=True, exist_ok=True)
    resolved = scenario.resolved()
    log = recorder(run_dir, run_id, resolved)
    bar = Progress(scenario.scenario.duration_s)
    bar.started_wall = time.monotonic()
    tty = getattr(out, "isatty", lambda: False)()
    shown = [0.0]

    def show(k: int, end: str = "") -> None:
        now = time.monotonic()
        if k == 0 and not end:
            bar.started_wall = now  # the real-time factor from the first tick, as on Zenoh
        if end or now - shown[0] >= (0.1 if tty else 2.0):
            shown[0] = now
            bar.sim_s, bar.ticks = k * rig.period_s, k
            tr, te = last.get("plant/truth"), last.get("controller/telemetry")
            if tr is not None and te is not None:
                bar.position_error_m = float(np.linalg.norm(np.subtract(tr.position, te.position_d)))
                bar.orientation_error_deg = math.degrees(quaternion_angle(tr.quaternion, te.quaternion_d))
            out.write(("\r" + bar.line() + "\x1b[K" + end) if tty else bar.line() + "\n")
            out.flush()

    last: dict = {}  # the progress line's truth and telemetry: the latest put
    outcome = None
    try:
        rig = build(resolved, run_id, log, last.__setitem__ if progress else None)
        result = loop(rig, scenario.faults.events, progress=show if progress else None)
        outcome = result.outcome
        killed_recorder = outcome.failed_node == "recorder" and outcome.exit_codes.get("recorder") == -9
        lines = finish(rig, result)
        if killed_recorder:
            log.write = lambda *a, **k: False
        with open(run_dir / "logs" / "inproc.log", "w") as f:
            for line in lines.values():
                f.write(json.dumps(line) + "\n")
        outcome.ticks = max(result.tick, 0)
        outcome.sim_time_s = outcome.ticks * rig.period_s
        outcome.exit_codes = {name: line["code"] for name, line in lines.items()} | {
            "recorder": outcome.exit_codes.get("recorder", 0)
        }
        if progress:
            show(outcome.ticks, "\n")
    except Exception as exc:  # noqa: BLE001 - e.g. a node that cannot be built: a failed run, named
        from ops.launcher import Outcome

        outcome = outcome or Outcome()
        outcome.ok = False
        outcome.reason = f"in-process rig error: {type(exc).__name__}: {exc}"
    finally:
        summary = log.finish()
        with open(run_dir / "logs" / "recorder.log", "w") as f:
            from ops.recorder import format_summary

            f.write(format_summary(summary) + "\n")
        outcome.wall_time_s = time.monotonic() - t_start
        status = {**dataclasses.asdict(outcome), "exit_code": outcome.exit_code}
        (run_dir / "status.json").write_text(json.dumps(status, indent=2) + "\n")
    if rerun != "off":
        from ops import monitor

        monitor.replay(run_dir / MCAP_NAME, sink=rerun, target=rerun_target)
    return outcome


# --- the study API --------------------------------------------------------------------------------------


@dataclasses.dataclass
class Result:
    """One in-process run: its outcome, the messages as they were put (per topic suffix), each node's report,
    and the per-tick arrays of the closed loop (row k = tick k; truth is the state at t_k, before the step).

    Arrays (K ticks): t; true position, quaternion, q, zeta (14, [v, omega, qdot]), actual_thrust [N],
    actual joint_torque_actual [Nm] (plant/truth); position_d, quaternion_d, q_d, x_hat, zeta_hat, tau,
    sigma, k1, k2 (NaN rows before the controller has gains), wrench_error, compute_s (controller/telemetry);
    thrust [N] and joint_torque [Nm] desired (controller/desired); command in [-100, 100] (driver/command)."""

    outcome: Any
    messages: dict[str, list]
    reports: dict[str, dict]
    run_dir: Path | None
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    q: np.ndarray
    zeta: np.ndarray
    actual_thrust: np.ndarray
    joint_torque_actual: np.ndarray
    position_d: np.ndarray
    quaternion_d: np.ndarray
    q_d: np.ndarray
    x_hat: np.ndarray
    zeta_hat: np.ndarray
    tau: np.ndarray
    sigma: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    wrench_error: np.ndarray
    task_error: list
    compute_s: np.ndarray
    mocap_valid: np.ndarray
    thrust: np.ndarray
    joint_torque: np.ndarray
    command: np.ndarray
    cpu_s: float = 0.0
    """CPU time of the ticks (this process) [s]; their wall time is ``outcome.wall_time_s``."""

    def position_error(self) -> np.ndarray:
        """|eta_1 - eta_1,d| per tick [m]."""
        return np.linalg.norm(self.position - self.position_d, axis=1)

    def orientation_error_deg(self) -> np.ndarray:
        """Angle of R_d^T R per tick [deg] (quaternion distance, sign-free)."""
        dot = np.abs(np.sum(self.quaternion * self.quaternion_d, axis=1))
        return np.degrees(2.0 * np.arccos(np.clip(dot, -1.0, 1.0)))

    def joint_error(self) -> np.ndarray:
        return self.q - self.q_d

    @property
    def ekf_rejected(self) -> dict:
        return dict(self.reports.get("controller", {}).get("ekf_rejected", {}))


def _rows(msgs: list, name: str) -> np.ndarray:
    """One array from a field of every message; rows of another length than the last (the controller's
    telemetry before it has a state: no gains) are NaN."""
    vals = [getattr(m, name) for m in msgs]
    if not vals:
        return np.zeros((0,))
    width = len(vals[-1]) if isinstance(vals[-1], list | tuple) else None
    if width is None:
        return np.array(vals, dtype=float)
    out = np.full((len(vals), width), np.nan)
    for i, v in enumerate(vals):
        if len(v) == width:
            out[i] = v
    return out


def _scenario(scenario: Any, overrides: Mapping[str, Any] | None):
    from ops import scenario as scenarios

    if isinstance(scenario, scenarios.Scenario):
        if overrides:
            return scenarios.validate(scenarios.apply_overrides(scenario.raw, overrides), scenario.path)
        return scenario
    if isinstance(scenario, Mapping):
        return scenarios.validate(scenarios.apply_overrides(scenario, overrides or {}))
    return scenarios.load(scenario, overrides)


def run(
    scenario: Any,
    overrides: Mapping[str, Any] | None = None,
    *,
    out_dir: str | Path | None = None,
    initial: Mapping[str, Any] | None = None,
) -> Result:
    """Run a scenario (a `ops.scenario.Scenario`, a name or file, or a scenario mapping; `overrides` as
    ``{"section.key": value}``) in this process and return its `Result`. With `out_dir`, the run directory
    of ``ops run`` is written under it (resolved scenario, run.mcap, status.json); without, nothing is
    written. `initial`: the plant's start (``Plant.reset`` keywords) instead of the reference's first
    set-point.
    A scenario that is not valid raises `bus.config.ConfigError` naming the key; a failed run returns with
    ``outcome.ok`` False and its reason."""
    from bus.config import ConfigError
    from ops.launcher import new_run_id

    sc = _scenario(scenario, overrides)
    if sc.unchecked:
        raise ConfigError(next(iter(sc.unchecked)), "; ".join(sc.unchecked.values()))
    if sc.scenario.mode != "lockstep":
        raise ConfigError(
            "scenario.mode", f"the in-process transport runs lockstep only, got {sc.scenario.mode!r}"
        )
    run_id = new_run_id(sc.name)
    resolved = sc.resolved()
    run_dir = log = None
    if out_dir is not None:
        run_dir = Path(out_dir) / run_id
        sc.write(run_dir)
        log = recorder(run_dir, run_id, resolved)
    tap: dict[str, list] = {}

    def keep(suffix: str, msg) -> None:
        got = tap.get(suffix)
        if got is None:
            got = tap[suffix] = []
        got.append(msg)

    try:
        rig = build(resolved, run_id, log, keep, initial)
        result = loop(rig, sc.faults.events)
        reports = finish(rig, result)
    finally:
        if log is not None:
            log.finish()
    outcome = result.outcome
    outcome.ticks = max(result.tick, 0)
    outcome.sim_time_s = outcome.ticks * rig.period_s
    outcome.wall_time_s = result.wall_s
    if run_dir is not None:
        status = {**dataclasses.asdict(outcome), "exit_code": outcome.exit_code}
        (run_dir / "status.json").write_text(json.dumps(status, indent=2) + "\n")
    res = _result(outcome, tap, reports, run_dir, rig.period_s)
    res.cpu_s = result.cpu_s
    return res


def _result(outcome, tap: dict, reports: dict, run_dir, period_s: float) -> Result:
    truth = tap.get("plant/truth", [])
    tel = tap.get("controller/telemetry", [])
    des = tap.get("controller/desired", [])
    cmd = tap.get("driver/command", [])
    z = [_rows(truth, f) for f in ("v", "omega", "qdot")]
    return Result(
        outcome=outcome, messages=tap, reports=reports, run_dir=run_dir,
        t=np.array([m.tick for m in tap.get("clock", [])], dtype=float) * period_s,
        position=_rows(truth, "position"), quaternion=_rows(truth, "quaternion"), q=_rows(truth, "q"),
        zeta=np.concatenate(z, axis=1) if truth else np.zeros((0, 0)),
        actual_thrust=_rows(truth, "thrust"), joint_torque_actual=_rows(truth, "joint_torque"),
        position_d=_rows(tel, "position_d"), quaternion_d=_rows(tel, "quaternion_d"), q_d=_rows(tel, "q_d"),
        x_hat=np.concatenate([_rows(tel, f) for f in ("position_hat", "quaternion_hat", "q_hat")], axis=1)
        if tel else np.zeros((0, 0)),
        zeta_hat=_rows(tel, "zeta_hat"), tau=_rows(tel, "tau"), sigma=_rows(tel, "sigma"),
        k1=_rows(tel, "k1"), k2=_rows(tel, "k2"), wrench_error=_rows(tel, "wrench_error"),
        task_error=[m.task_error for m in tel], compute_s=_rows(tel, "compute_ns") * 1e-9,
        mocap_valid=np.array([m.mocap_valid for m in tel], dtype=bool),
        thrust=_rows(des, "thrust"), joint_torque=_rows(des, "joint_torque"),
        command=_rows(cmd, "thruster_command"),
    )  # fmt: skip


__all__ = ["CHAIN", "WALL_CLOCK_FIELDS", "Result", "Rig", "build", "finish", "loop", "run", "run_in_process"]
