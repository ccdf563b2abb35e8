"""The launcher and supervisor of one run (issue 5): start the process set, wait until every node is alive,
arm, supervise to the end, stop in a safe order, leave a run directory.

- Each node is a `NodeSpec` started with ``subprocess.Popen`` in its own process group
(``start_new_session``),
  stdout+stderr to ``RUN/logs/<node>.log``, with the bus endpoints in its environment
  (``bus.session.env_for``:
  the launcher listens on one free loopback port, every node connects to it).
- The supervisor loop (every `POLL_S`) ends the run as *failed*, with the reason, when a child dies (non-zero
  exit, or any exit before the run's end), when a node reports ``stall``/``error`` on ``ops/events``, or when
  the
  run stops answering: no clock progress for ``scenario.stall_timeout_s`` of wall time.
- A rig node's clean exit (code 0) counts as the run's end once the clock stream has reached the duration;
  the supervisor waits up to ``stall_timeout_s`` for the stream to catch up (on a loaded host it lags by
  seconds), and so it does, once every rig node has exited, before the recorder is stopped.
- Stop order (`STOP_RANKS`): a ``disarm`` event, then controller and thruster driver (thrust goes to zero),
then
  plant and mocap bridge, then the monitor, the recorder last; each rank gets SIGTERM, then SIGKILL after its
  grace time. Ctrl-C (SIGINT) in the launcher takes the same path and keeps the log.
- Scheduled faults (``[[faults.events]]``) of kind ``kill``/``pause`` are applied here to the node's process
  group at their sim time; the others are announced as ``ops/events`` kind ``fault`` (text: the fault as
  JSON).

`Supervisor` is the logic and is driven by a `RunLink` (the launcher's view of the bus); `BusLink` is the one
on Zenoh, through ``bus`` only.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from ops.progress import Display, Progress

POLL_S = 0.02
SETTLE_S = 0.3
"""Wall time between the last liveliness token and the start event: a token seen by the launcher does not
prove that every publisher has already learnt of every subscriber (measured: without it the recorder missed
tick 0 of the clock in about one run in ten)."""
STOP_RANKS = {
    "controller": 0,
    "thruster_driver": 0,
    "plant_emulator": 1,
    "mocap_bridge": 1,
    "monitor": 2,
    "recorder": 3,
}
ARM_WAITS_FOR = {
    "plant_emulator": "clock",
    "mocap_bridge": "mocap/pose",
    "controller": "controller/telemetry",
    "thruster_driver": "driver/command",
}
"""Real time: the topic of each rig node the launcher must have received before it arms the driver."""
DISARM_WAIT_S = 0.5
"""How long a stop waits for the driver's first disarmed command before it signals the processes."""
GRACE_S = {"normal": (2.0, 2.0, 3.0, 5.0), "failed": (0.25, 0.25, 0.3, 0.8)}
"""SIGTERM -> SIGKILL grace per stop rank; a failed run stops fast (the issue: exit within 2 s)."""


@dataclass(frozen=True)
class NodeSpec:
    """One child process: `name` (also its liveliness token ``alive/<name>``), its command line."""

    name: str
    argv: tuple[str, ...]
    alive_token: bool = True
    """Whether the start barrier waits for its token (every node of the rig declares one)."""
    exits_at_end: bool = True
    """Whether it stops by itself at the run's end (the rig nodes do; recorder and monitor are stopped)."""

    @property
    def rank(self) -> int:
        return STOP_RANKS.get(self.name, 1)


@dataclass
class Outcome:
    """How a run ended; written to ``RUN/status.json``."""

    ok: bool = False
    reason: str = ""
    failed_node: str = ""
    interrupted: bool = False
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    ticks: int = 0
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    degraded: list[str] = field(default_factory=list)
    """What went wrong in a run that went on (a node killed or hung by a fault with on_failure = "continue",
    its restart): the run is "degraded", not "completed"."""

    @property
    def exit_code(self) -> int:
        if self.ok:
            return 0
        return 130 if self.interrupted else 1


class RunLink(Protocol):
    """The launcher's side of the bus for one run."""

    def wait_alive(self, names: Sequence[str], timeout_s: float, abort: Callable[[], str]) -> list[str]:
        """Wait for the liveliness tokens of `names`; the names still missing (empty: all alive). Returns
        (with the missing names) when `abort()` gives a reason."""

    def start(self) -> None:
        """Publish the start event (the common start instant)."""

    def event(self, kind: str, node: str = "", text: str = "", tick: int = 0) -> None:
        """Publish an OpsEvent."""

    def drain(self) -> list[tuple[str, bytes]]:
        """Messages received since the last call: (key suffix, payload)."""

    def rejoin(self, name: str) -> bool:
        """Let a restarted node rejoin the run (True once done; False while it is not alive yet)."""

    def close(self) -> None: ...


class Supervisor:
    """Runs the process set `specs` for one run (see module docstring)."""

    def __init__(
        self,
        specs: Sequence[NodeSpec],
        run_dir: Path,
        *,
        duration_s: float,
        period_s: float,
        env: dict[str, str] | None = None,
        start_timeout_s: float = 30.0,
        stall_timeout_s: float = 5.0,
        faults: Sequence[Any] = (),
        progress: bool = True,
        out=None,
        hang_timeout_s: float = 0.0,
        realtime: bool = False,
        external: Sequence[str] = (),
        clock_offset_bound_s: float | None = None,
    ):
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"node names must be unique, got {names}")
        self.specs = list(specs)
        self.run_dir = Path(run_dir)
        self.duration_s = float(duration_s)
        self.period_s = float(period_s)
        self.env = {**os.environ, **(env or {})}
        self.start_timeout_s = start_timeout_s
        self.stall_timeout_s = stall_timeout_s
        self.faults = sorted(faults, key=lambda f: f.at_s)
        self.show_progress = progress
        self.out = out or sys.stderr
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Any] = {}
        self.progress = Progress(duration_s)
        self.outcome = Outcome()
        self._paused: dict[str, float] = {}
        self.hang_timeout_s = float(hang_timeout_s)
        self._last_output: dict[str, float] = {}  # rig node -> wall time its output topic was last seen
        self._tolerated: dict[str, str] = {}  # node -> why its failure does not fail the run (a fault's)
        self._hung: set[str] = set()
        self._restarts: dict[str, float] = {}  # node -> wall time to start it again
        self._rejoining: dict[str, float] = {}  # restarted node -> wall time of its restart
        self._rejoin_sent: dict[str, float] = {}
        self._fault_ends: list[tuple[float, dict]] = []
        self._t0 = time.monotonic()
        self._last_plain = 0.0
        self._display: Display | None = None
        self.realtime = realtime
        self.external = tuple(external)
        self.clock_offset_bound_s = clock_offset_bound_s
        """Real time: each node's clock offset is measured before start and checked against this bound."""
        self.clock_offsets: dict[str, tuple[int, int]] = {}
        """Nodes started elsewhere (`ops node`): waited for at the start barrier, not spawned here."""
        self.armed = False
        self.published: set[str] = set()
        self.disarmed_seen = False

    # -- processes --------------------------------------------------------------------------------------
    def spawn(self) -> None:
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        for spec in self.specs:
            self._spawn_one(spec, "wb")
        self._write_processes()

    def _spawn_one(self, spec: NodeSpec, mode: str) -> None:
        """Start one child (`mode` "wb" for its log at the start, "ab" on a restart)."""
        if spec.name in self.logs:
            self.logs[spec.name].close()
        log = open(self.run_dir / "logs" / f"{spec.name}.log", mode)  # noqa: SIM115 - closed in _close_logs
        self.logs[spec.name] = log
        self.procs[spec.name] = subprocess.Popen(
            list(spec.argv),
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=self.env,
            start_new_session=True,
            preexec_fn=_die_with_parent,
            cwd=os.getcwd(),
        )

    def _write_processes(self) -> None:
        info = {
            s.name: {"pid": self.procs[s.name].pid, "argv": list(s.argv), "log": f"logs/{s.name}.log"}
            for s in self.specs
            if s.name in self.procs
        }
        (self.run_dir / "processes.json").write_text(json.dumps(info, indent=2) + "\n")

    def _signal(self, name: str, sig: int) -> None:
        proc = self.procs[name]
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass

    def dead_child(self, started: bool) -> tuple[str, str] | None:
        """(node, reason) for the first child that died in a way that fails the run."""
        for spec in self.specs:
            rc = self.procs[spec.name].poll()
            if rc is None or spec.name in self._tolerated:
                continue
            if rc != 0:
                how = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exited with code {rc}"
                said = _last_line(self.run_dir / "logs" / f"{spec.name}.log") if rc > 0 else ""
                return (
                    spec.name,
                    f"{spec.name} {how}{': ' + said if said else ''} (log: logs/{spec.name}.log)",
                )
            near_end = started and self.progress.sim_s >= self.duration_s - 1.5 * self.period_s
            if not (spec.exits_at_end and near_end):
                return spec.name, f"{spec.name} exited early (code 0) at sim time {self.progress.sim_s:.2f} s"
        return None

    def stop(self, failed: bool) -> None:
        """Stop every child in rank order: SIGTERM, then SIGKILL after the rank's grace time."""
        grace = GRACE_S["failed" if failed else "normal"]
        for name in list(self._paused):
            self._signal(name, signal.SIGCONT)
        for rank in sorted({s.rank for s in self.specs}):
            group = [s.name for s in self.specs if s.rank == rank]
            for name in group:
                self._signal(name, signal.SIGTERM)
            deadline = time.monotonic() + grace[min(rank, len(grace) - 1)]
            for name in group:
                try:
                    self.procs[name].wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    self._signal(name, signal.SIGKILL)
                    self.procs[name].wait(timeout=5.0)
        self.outcome.exit_codes = {n: p.returncode for n, p in self.procs.items()}

    def _close_logs(self) -> None:
        for log in self.logs.values():
            log.close()

    # -- faults -----------------------------------------------------------------------------------------
    def _apply_faults(self, link: RunLink) -> None:
        now = time.monotonic()
        while self._fault_ends and self.progress.sim_s >= self._fault_ends[0][0]:
            _, fields = self._fault_ends.pop(0)  # where a windowed fault ends (announced, as its start)
            link.event(
                "fault", fields.get("node", ""), json.dumps({**fields, "phase": "end"}), self.progress.ticks
            )
        for name, until in list(self._paused.items()):
            if now >= until:
                self._signal(name, signal.SIGCONT)
                del self._paused[name]
                self._tolerated.pop(name, None)  # back: its failures count again
                self._last_output[name] = now  # its outputs resume from now
                self.progress.last_progress_wall = now  # a lockstep pause stops sim time: not a stall
        for name, at in list(self._restarts.items()):
            if now >= at and self.procs[name].poll() is not None:
                del self._restarts[name]
                self._spawn_one(next(s for s in self.specs if s.name == name), "ab")
                self._write_processes()
                self._rejoining[name] = now
                self._last_output[name] = now
                self.outcome.degraded.append(f"{name} restarted at sim time {self.progress.sim_s:.2f} s")
        for name, since in list(self._rejoining.items()):
            if self._last_output.get(name, 0.0) > since:  # its output is back: it rejoined
                del self._rejoining[name]
                self._tolerated.pop(name, None)
                self.outcome.degraded.append(f"{name} rejoined at sim time {self.progress.sim_s:.2f} s")
            elif now - self._rejoin_sent.get(name, 0.0) >= REJOIN_RESEND_S and link.rejoin(name):
                self._rejoin_sent[name] = now  # alive: the run's start (and arm) again until it answers
        while self.faults and self.progress.sim_s >= self.faults[0].at_s:
            fault = self.faults.pop(0)
            fields = dataclasses.asdict(fault) if dataclasses.is_dataclass(fault) else dict(fault)
            link.event("fault", fault.node, json.dumps({**fields, "phase": "start"}), self.progress.ticks)
            if fields.get("duration_s", 0.0) > 0:
                self._fault_ends.append((fields["at_s"] + fields["duration_s"], fields))
                self._fault_ends.sort(key=lambda e: e[0])
            go_on = getattr(fault, "on_failure", "stop") == "continue"
            if go_on and fault.kind in ("kill", "pause") and fault.node in self.procs:
                self._tolerated[fault.node] = f"{fault.kind} fault at {fault.at_s:g} s"
                self.outcome.degraded.append(
                    f"{fault.node} {'killed' if fault.kind == 'kill' else 'paused'} "
                    f"by a fault at sim time {self.progress.sim_s:.2f} s; the run "
                    "went on (on_failure = continue)"
                )
            if fault.kind == "kill" and fault.node in self.procs:
                self._signal(fault.node, signal.SIGKILL)
                if getattr(fault, "restart", False):
                    self._restarts[fault.node] = now + RESTART_DELAY_S
            elif fault.kind == "pause" and fault.node in self.procs:
                self._signal(fault.node, signal.SIGSTOP)
                self._paused[fault.node] = now + fault.duration_s

    def _check_hangs(self) -> tuple[str, str] | None:
        """Real time (`hang_timeout_s` > 0): a rig node alive but silent on its output topic for longer is
        hung: (node, reason) to fail the run, or, when a fault with on_failure = "continue" made it so, noted
        in the outcome's `degraded` and the run goes on."""
        if not self.hang_timeout_s or self.progress.started_wall is None:
            return None
        now = time.monotonic()
        for node, topic in OUTPUTS.items():
            if node not in self.procs or self.procs[node].poll() is not None or node in self._rejoining:
                continue
            last = self._last_output.get(node, self.progress.started_wall)
            silent = now - last
            if silent <= self.hang_timeout_s:
                self._hung.discard(node)
                continue
            if self.progress.sim_s >= self.duration_s - self.hang_timeout_s - 1.5 * self.period_s:
                continue  # the end: nodes stop publishing one after another
            if node in self._hung:
                continue
            self._hung.add(node)
            what = f"{node} hung: no {topic} for {silent:.2f} s while its process is alive"
            if node in self._tolerated:
                self.outcome.degraded.append(f"{what} (from the {self._tolerated[node]}; the run went on)")
                continue
            return node, f"{what} (log: logs/{node}.log)"
        return None

    # -- time base --------------------------------------------------------------------------------------
    def _check_clocks(self, link: RunLink, names: Sequence[str]) -> str:
        """Real time: measure each node's clock offset (`bus.lifecycle.Control.probe`), log it as an event,
        and give the failure reason when a node does not answer or is beyond the bound ('' otherwise)."""
        from bus.clock import check_offsets

        probe = getattr(link, "probe", None)
        if self.clock_offset_bound_s is None or probe is None:
            return ""
        names = [n for n in names if n in ARM_WAITS_FOR]  # the rig's runners (the recorder does not answer)
        self.clock_offsets = probe(names)
        link.event(
            "info", "", "clock offsets [ns, round trip ns]: " + json.dumps(self.clock_offsets, sort_keys=True)
        )
        silent = sorted(set(names) - set(self.clock_offsets))
        if silent:
            self.outcome.failed_node = silent[0]
            return f"no answer to the clock probe from {', '.join(silent)}"
        reason = check_offsets(self.clock_offsets, self.clock_offset_bound_s)
        if reason:
            self.outcome.failed_node = max(self.clock_offsets, key=lambda n: abs(self.clock_offsets[n][0]))
        return reason

    # -- arming -----------------------------------------------------------------------------------------
    def _arm_when_publishing(self, link: RunLink) -> None:
        """Real time: arm the driver once every rig node of this run has published (`ARM_WAITS_FOR`)."""
        if self.armed or not self.realtime:
            return
        names = {s.name for s in self.specs} | set(self.external)
        want = {ARM_WAITS_FOR[n] for n in names if n in ARM_WAITS_FOR}
        if want <= self.published:
            link.event("arm", "thruster_driver", "every node alive and publishing")
            self.armed = True
            watch = getattr(link, "watch", None)
            if watch is not None:
                watch(())  # the supervisor's drain stays as light as in lockstep

    def _wait_disarmed(self, link: RunLink, timeout_s: float = DISARM_WAIT_S) -> None:
        """After a disarm: wait (at most `timeout_s`) until the driver has published a disarmed command, so
        that the plant's latest command is zero before anything is stopped."""
        if (
            not self.realtime
            or "thruster_driver" not in self.procs
            or self.procs["thruster_driver"].poll() is not None
        ):
            return
        watch = getattr(link, "watch", None)
        if watch is not None:
            watch(("driver/command",))
        end = time.monotonic() + timeout_s
        while not self.disarmed_seen and time.monotonic() < end:
            time.sleep(POLL_S / 4)
            for suffix, payload in link.drain():
                self.progress.feed(suffix, payload)
                if suffix == "driver/command" and b'"armed":false' in payload:
                    self.disarmed_seen = True

    # -- the run ----------------------------------------------------------------------------------------
    def _pump(self, link: RunLink) -> str:
        """Feed the progress from the bus; a failure reason from a node's event, or ''."""
        now = time.monotonic()
        for suffix, payload in link.drain():
            node = OUTPUT_OF.get(suffix)
            if node is not None:
                self._last_output[node] = now
            self.progress.feed(suffix, payload)
            self.published.add(suffix)
            if suffix == "driver/command" and b'"armed":false' in payload:
                self.disarmed_seen = True
        while self.progress.events:
            ev = self.progress.events.pop(0)
            if ev.kind in ("stall", "error"):
                if ev.node in self._tolerated:
                    continue
                self.outcome.failed_node = ev.node
                return f"{ev.node or 'a node'} reported {ev.kind}: {ev.text}"
        return ""

    def _print(self, text: str, end: str = "\n") -> None:
        """A progress bar on a terminal; on a pipe or file, a plain line every 2 s (and the last one)."""
        if not self.show_progress:
            return
        if self._display is None:  # a rich bar on a terminal, plain lines otherwise (ops.progress.Display)
            self._display = Display(self.out)
        self._display.show(self.progress, final=end == "\n")

    def run(self, link_factory: Callable[[], RunLink]) -> Outcome:
        """Start, supervise, stop. Never raises for a failed run: the reason is in the outcome."""
        out = self.outcome
        link = None
        failed = True
        self.run_dir.mkdir(parents=True, exist_ok=True)
        try:
            link = link_factory()
            self.spawn()

            def abort() -> str:
                d = self.dead_child(started=False)
                return d[1] if d else ""

            waiting = [s.name for s in self.specs if s.alive_token] + list(self.external)
            missing = link.wait_alive(waiting, self.start_timeout_s, abort)
            dead = self.dead_child(started=False)
            if dead:
                out.failed_node, out.reason = dead
                return out
            if missing:
                out.failed_node = missing[0]
                out.reason = (
                    f"not alive after {self.start_timeout_s:g} s: {', '.join(missing)} "
                    f"(see logs/{missing[0]}.log)"
                )
                return out
            reason = self._check_clocks(link, waiting)
            if reason:
                out.reason = reason
                return out
            time.sleep(SETTLE_S)
            # Lockstep: arm before start: the driver holds the event until its tick 0, so every run arms at
            # tick 0 (sent after start, it could land at tick 0 or 1: not deterministic), and its tick 0 runs
            # only once every node upstream has published tick 0 (the gates). Real time: arm once every node
            # is alive and has published (ARM_WAITS_FOR), see _arm_when_publishing.
            if not self.realtime:
                link.event("arm", "thruster_driver", "every node alive; lockstep gates: armed from tick 0")
                self.armed = True
            link.start()
            self.progress.started_wall = time.monotonic()
            self.progress.last_progress_wall = time.monotonic()
            last_draw = 0.0
            while True:
                reason = self._pump(link)
                if reason:
                    out.reason = reason
                    return out
                dead = self.dead_child(started=True)
                # a clean exit at the end may be ahead of the last clock messages: on a busy host (this
                # process is not real-time, the nodes are) they can take a while, so wait for them while
                # the clock still moves (a stall timeout without progress ends the wait), not a fixed time
                quiet_since = time.monotonic()
                while (
                    dead
                    and self.procs[dead[0]].returncode == 0
                    and time.monotonic() - max(quiet_since, self.progress.last_progress_wall)
                    < self.stall_timeout_s
                ):
                    time.sleep(POLL_S)
                    reason = self._pump(link)
                    if reason:
                        out.reason = reason
                        return out
                    dead = self.dead_child(started=True)
                if dead:
                    out.failed_node, out.reason = dead
                    return out
                self._apply_faults(link)
                hung = self._check_hangs()
                if hung:
                    out.failed_node, out.reason = hung
                    return out
                self._arm_when_publishing(link)
                rig = [s for s in self.specs if s.exits_at_end]
                counted = [s for s in rig if s.name not in self._tolerated]  # a tolerated one is stopped
                if counted and all(self.procs[s.name].poll() == 0 for s in counted):
                    # let the recorder (which follows the same stream) catch up before it is stopped
                    wait_end = time.monotonic() + self.stall_timeout_s
                    while (
                        self.progress.sim_s < self.duration_s - 1.5 * self.period_s
                        and time.monotonic() < wait_end
                    ):
                        time.sleep(0.05)
                        self._pump(link)
                    out.ok = True
                    out.reason = "completed"
                    failed = False
                    return out
                if (
                    not self._paused
                    and time.monotonic() - self.progress.last_progress_wall > self.stall_timeout_s
                ):
                    out.reason = (
                        f"the run stopped answering: no clock progress for {self.stall_timeout_s:g} s "
                        f"(last sim time {self.progress.sim_s:.2f} s, tick {self.progress.ticks})"
                    )
                    return out
                now = time.monotonic()
                if now - last_draw > 0.1:
                    self.progress.update_errors()
                    self._print(self.progress.line(), end="")
                    last_draw = now
                time.sleep(POLL_S)
        except KeyboardInterrupt:
            out.interrupted = True
            out.reason = f"interrupted by the operator (Ctrl-C) at sim time {self.progress.sim_s:.2f} s"
            return out
        except Exception as exc:  # noqa: BLE001 - the launcher's own failure still stops every child
            out.reason = f"launcher error: {type(exc).__name__}: {exc}"
            return out
        finally:
            # a second Ctrl-C must not leave orphans: ignore SIGINT while stopping
            old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
            try:
                if link is not None:
                    try:
                        self.disarmed_seen = False
                        link.event("disarm", "thruster_driver", out.reason)
                        self._wait_disarmed(link)
                        # the run status, for the log itself (ops.recorder attaches it as status.json)
                        link.event(
                            "info",
                            "recorder",
                            json.dumps(
                                {
                                    "ok": out.ok,
                                    "reason": out.reason,
                                    "failed_node": out.failed_node,
                                    "interrupted": out.interrupted,
                                    "exit_code": out.exit_code,
                                }
                            ),
                        )
                        # the run is over: monitors attached from outside (`ops monitor RUN`) stop on this
                        link.event("stop", "monitor", out.reason or "run ended")
                    except Exception:  # noqa: BLE001 - the bus may be the thing that failed
                        pass
                if self.procs:
                    self.stop(failed=failed)
                if link is not None:
                    try:
                        for suffix, payload in link.drain():
                            self.progress.feed(suffix, payload)
                    except Exception:  # noqa: BLE001
                        pass
                    link.close()
                self._close_logs()
                out.sim_time_s = self.progress.sim_s
                out.ticks = self.progress.ticks
                out.wall_time_s = time.monotonic() - self._t0
                self.progress.update_errors()
                self._print(self.progress.line())
                status = {**dataclasses.asdict(out), "exit_code": out.exit_code}
                (self.run_dir / "status.json").write_text(json.dumps(status, indent=2) + "\n")
            finally:
                if old is not None:
                    signal.signal(signal.SIGINT, old)


def _last_line(path: Path, limit: int = 300) -> str:
    """The last non-empty line of a child's log (what it said as it exited), at most `limit` characters."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, f.seek(0, 2) - 4096))
            lines = [ln.strip() for ln in f.read().decode(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1][:limit] if lines else ""


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the launcher dies, even by SIGKILL (Linux PR_SET_PDEATHSIG),
    so a killed `ops run` leaves no orphans (children in their own sessions see no Ctrl-C)."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


class BusLink:
    """`RunLink` on Zenoh: the launcher's `bus.lifecycle.Control` (listening on the run's hub endpoint) and
    passive subscriptions to the topics the progress line and the supervisor read (`WATCHED`), not to
    ``aiauv/<run>/**``: every extra subscriber costs each publisher a put and this process a decode (measured
    0.6 ms of CPU per tick on 2 cores for the whole key space, a tenth of the rig's real-time factor)."""

    WATCHED = ("clock", "ops/events", "plant/truth", "controller/telemetry")
    REALTIME = ("mocap/pose", "driver/command")
    """Watched too in real time until the driver is armed: what arming waits for (ARM_WAITS_FOR); `watch`
    changes them (a stop watches ``driver/command`` for the disarmed command; in lockstep the plant cannot
    step without the driver's next command, which is disarmed)."""
    HANG_WATCHED = REALTIME
    """Watched too when hangs are detected (real time): every rig node's output (`OUTPUTS`)."""

    def __init__(self, run_id: str, config: Any, realtime: bool = False, watch_hangs: bool = False):
        from bus import keys
        from bus.lifecycle import Control, PassiveSubscriber

        self.run_id = run_id
        self.control = Control(run_id, config)
        self.start_ns = 0
        topics = self.WATCHED + (self.HANG_WATCHED if watch_hangs else ())
        watched = [keys.key(run_id, suffix) for suffix in topics]
        self.sub = PassiveSubscriber(self.control.session, run_id, watched)
        self.extra = None
        if realtime:
            self.watch(self.REALTIME)
        self._prefix = keys.run_prefix(run_id) + "/"
        self._nodes: list[str] = []

    def wait_alive(self, names: Sequence[str], timeout_s: float, abort: Callable[[], str]) -> list[str]:
        want = set(names)
        self._nodes = sorted(want)
        end = time.monotonic() + timeout_s
        while True:
            if self.control.liveliness.wait(lambda alive: want <= alive, 0.1):
                return []
            if abort() or time.monotonic() > end:
                return sorted(want - self.control.alive())

    def start(self) -> None:
        self.start_ns = self.control.start(self._nodes)

    def rejoin(self, name: str) -> bool:
        """A restarted node: once its token is back, the run's start event again (the same start instant,
        for it alone) and, for the driver, arm. False while it is not alive yet."""
        if name not in self.control.alive():
            return False
        self.control.event("start", node=name, start_ns=self.start_ns, nodes=self._nodes)
        if name == "thruster_driver":
            self.control.event("arm", node=name)
        return True

    def probe(self, names: Sequence[str]) -> dict[str, tuple[int, int]]:
        return self.control.probe(names)

    def event(self, kind: str, node: str = "", text: str = "", tick: int = 0) -> None:
        self.control.event(kind, node=node, text=text, tick=tick)

    def watch(self, suffixes: Sequence[str]) -> None:
        """Watch `suffixes` besides `WATCHED` from now on (none: stop watching them)."""
        from bus import keys
        from bus.lifecycle import PassiveSubscriber

        if self.extra is not None:
            self.extra.close()
            self.extra = None
        if suffixes:
            exprs = [keys.key(self.run_id, s) for s in suffixes]
            self.extra = PassiveSubscriber(self.control.session, self.run_id, exprs)

    def drain(self) -> list[tuple[str, bytes]]:
        n = len(self._prefix)
        items = self.sub.drain() + (self.extra.drain() if self.extra is not None else [])
        return [(key[n:], payload) for key, payload, _ in items if key.startswith(self._prefix)]

    def close(self) -> None:
        try:
            if self.extra is not None:
                self.extra.close()
            self.sub.close()
        finally:
            self.control.close()


RIG = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")
OUTPUTS = {
    "plant_emulator": "clock",
    "mocap_bridge": "mocap/pose",
    "controller": "controller/telemetry",
    "thruster_driver": "driver/command",
}
"""The topic each rig node publishes every tick: silent longer than `scenario.hang_timeout_s` = hung."""
OUTPUT_OF = {topic: node for node, topic in OUTPUTS.items()}
REJOIN_RESEND_S = 0.3
"""A restarted node gets the run's start event every this often [s] once alive, until its output appears (a
token seen does not prove its subscription to ops/events is known yet: as SETTLE_S at the start)."""
RESTART_DELAY_S = 0.2
"""Wall time between a `kill` fault with restart = true and the node's new start."""
BUS_FILE = "bus.json"  # the [bus] section a process outside the launcher uses to join the live run
MCAP_NAME = "run.mcap"


def new_run_id(name: str) -> str:
    """``<scenario>-<YYYYmmdd-HHMMSS>-<4 hex>``: a valid key chunk, unique per launch."""
    import secrets

    return f"{name}-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"


def plan(
    run_id: str,
    run_dir: Path,
    resolved: Path,
    rerun: str = "off",
    rerun_target: str = "",
    python: str = sys.executable,
) -> list[NodeSpec]:
    """The process set of a run: the four rig processes, the recorder, and the monitor when Rerun is on
    (``rerun``: spawn | connect | save | off; `rerun_target`: the URL for connect, the .rrd for save)."""
    common = ("--scenario", str(resolved), "--run-id", run_id)
    specs = [NodeSpec(name, (python, "-m", name, *common)) for name in RIG]
    specs.append(
        NodeSpec(
            "recorder",
            (
                python,
                "-m",
                "ops.recorder",
                "--run-id",
                run_id,
                "--out",
                str(Path(run_dir) / MCAP_NAME),
                "--scenario",
                str(resolved),
            ),
            exits_at_end=False,
        )
    )
    if rerun != "off":
        if rerun == "save" and not rerun_target:
            rerun_target = str(Path(run_dir) / "run.rrd")
        argv = [
            python,
            "-m",
            "ops.monitor",
            "--run-id",
            run_id,
            "--scenario",
            str(resolved),
            "--rerun",
            rerun,
        ]
        if rerun_target:
            argv.append(rerun_target)
        specs.append(NodeSpec("monitor", tuple(argv), exits_at_end=False))  # waited for: alive/monitor
    return specs


def run_scenario(
    scenario: Any,
    out_dir: Path,
    *,
    rerun: str = "off",
    rerun_target: str = "",
    progress: bool = True,
    out=None,
    run_id: str | None = None,
    without: Sequence[str] = (),
) -> tuple[Outcome, Path]:
    """Launch one validated `ops.scenario.Scenario`: write the run directory (resolved scenario, logs,
    processes.json, status.json, run.mcap), supervise, stop. Returns (outcome, run directory). `run_id`
    (a valid key chunk; default `new_run_id`) names the run and its directory (``ops campaign`` passes one
    made from the resolved scenario's hash). With ``scenario.transport = "inproc"`` the nodes run in this
    process instead (`ops.inproc.run_in_process`: the same run directory, without processes.json and
    bus.json)."""
    import shutil

    from bus.config import to_mapping
    from bus.session import BusConfig, env_for, launcher_configs

    if run_id is None:
        run_id = new_run_id(scenario.name)
    run_dir = Path(out_dir) / run_id
    resolved = scenario.write(run_dir)
    if scenario.path is not None and Path(scenario.path).suffix == ".toml":
        shutil.copyfile(scenario.path, run_dir / "scenario.toml")
    if scenario.scenario.transport == "inproc":  # the same nodes in this process, no Zenoh (ops.inproc)
        from ops import inproc

        outcome = inproc.run_in_process(
            scenario, run_dir, run_id, progress=progress, out=out, rerun=rerun, rerun_target=rerun_target
        )
        return outcome, run_dir
    base = scenario.configs.get("bus") or BusConfig()
    router = None
    if base.connect:
        print(
            f"ops run: bus.connect {list(base.connect)} is not used by ops run: every process connects "
            "to the run's own endpoint",
            file=out or sys.stderr,
        )
    if base.access_control:  # bus.access: credentials per run, a router that authenticates and filters
        router, hub, node_cfg, access_dir = start_router(run_id, run_dir, base)
        env = env_for(node_cfg, str(access_dir))
    else:
        hub, node_cfg = launcher_configs(base=base)
        env = env_for(node_cfg)
    env = {**env, "PYTHONUNBUFFERED": "1", "RERUN_DISABLE_ANALYTICS": "1"}
    # How an outside process (`ops monitor RUN_ID`, `python -m bus.echo`) joins this run while it is live: the
    # endpoints, no secret (the credentials are in RUN/access/, which only the run's user can read).
    (run_dir / BUS_FILE).write_text(json.dumps(to_mapping(node_cfg), indent=2) + "\n")
    s = scenario.scenario
    unknown = sorted(set(without) - set(RIG))
    if unknown:
        raise ValueError(f"--without: not a rig node: {', '.join(unknown)} (nodes: {', '.join(RIG)})")
    specs = [sp for sp in plan(run_id, run_dir, resolved, rerun, rerun_target) if sp.name not in without]
    if without:
        endpoint = ", ".join(node_cfg.connect)
        for name in without:
            print(
                f"waiting for {name}: on its computer, with a copy of {run_dir} (scenario.json, "
                f"access/{name}.json): ops node {name} --run {run_id} --connect {endpoint} (this host's "
                'address in place of 127.0.0.1: [bus] listen = ["tcp/0.0.0.0:PORT"] in the scenario)',
                file=out or sys.stderr,
                flush=True,
            )
    sup = Supervisor(
        specs,
        run_dir,
        duration_s=s.duration_s,
        period_s=scenario.rates.period_s,
        env=env,
        start_timeout_s=s.start_timeout_s,
        stall_timeout_s=s.stall_timeout_s,
        faults=scenario.faults.events,
        progress=progress,
        out=out,
        hang_timeout_s=s.hang_timeout_s if s.mode == "realtime" else 0.0,
        realtime=s.mode == "realtime",
        external=tuple(without),
        clock_offset_bound_s=base.clock_offset_bound_s if s.mode == "realtime" else None,
    )
    try:
        outcome = sup.run(
            lambda: BusLink(run_id, hub, realtime=s.mode == "realtime", watch_hangs=s.mode == "realtime")
        )
    finally:
        if router is not None:
            stop_router(router)
    return outcome, run_dir


ROUTER_START_S = 10.0


def start_router(run_id: str, run_dir: Path, base: Any, python: str = sys.executable):
    """Credentials for the run (``RUN/access/``, 0700) and its router (``python -m bus.router``, log
    ``RUN/logs/router.log``), waited for until it listens. Returns (process, the launcher's config with the
    ``ops`` credentials, every node's config, the access directory); RuntimeError naming the log if the router
    does not come up."""
    from bus.access import credentials_path, write_credentials
    from bus.session import access_configs

    access_dir = write_credentials(run_dir)
    router_cfg, node_cfg = access_configs(base=base)
    (run_dir / "logs").mkdir(parents=True, exist_ok=True)
    log_path = run_dir / "logs" / "router.log"
    argv = [python, "-m", "bus.router", "--run-id", run_id, "--access-dir", str(access_dir)]
    for ep in router_cfg.listen:
        argv += ["--listen", ep]
    if not base.low_latency:
        argv.append("--no-low-latency")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=_die_with_parent,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    end = time.monotonic() + ROUTER_START_S
    while b"router listening on" not in log_path.read_bytes():
        if proc.poll() is not None or time.monotonic() > end:
            stop_router(proc)
            raise RuntimeError(f"the run's router did not start (log: {log_path})")
        time.sleep(0.02)
    ops_cfg = dataclasses.replace(node_cfg, credentials=str(credentials_path(run_dir, "ops")))
    return proc, ops_cfg, node_cfg, access_dir


def stop_router(proc: subprocess.Popen, grace_s: float = 0.1) -> None:
    """SIGTERM to the router (every node has stopped: it has nothing to keep), SIGKILL after `grace_s`."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=3.0)
