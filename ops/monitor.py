"""Rerun monitoring of a run: live from the bus (`attach`) or from a finished MCAP (`replay`).

`Monitor` is the pure part (no Zenoh): it takes messages (key suffix, JSON payload) and logs them to a
`rerun.RecordingStream` on two timelines, ``sim_time`` (the message's stamp less the clock's offset) and
``tick`` (the lockstep tick the message belongs to):

- ``world/robot/link<i>``: an entity per link (i = 1..9) whose ``Transform3D`` is the link's pose from
  ``plant/truth`` (centre, orientation); under it, in the link's own frame, ``capsule`` (static: the vehicle
  description's length and radius) and ``thrust`` (one arrow per thruster on that link: actual thrust,
  ``arrow_m_per_n`` metres per newton, from the thruster's point along its direction). Without a vehicle
  description, ``world/links`` is a line through the link centres. ``world/mocap`` is the measured base-link
  pose (a box; cleared while frames are invalid);
- ``plots/...``: references and states (position, zyx Euler angles in degrees, joints), their errors, sigma,
  adaptive gains k1/k2, thruster commands and forces, joint torques, controller compute time and budget, input
  ages and mocap validity; ``events`` the ops/events text log;
- `blueprint()` lays these out (3D view beside tabs of time series).

The monitor must never slow the rig: the bus's passive subscription only queues samples on Zenoh's thread; the
monitor decimates in sim time (`scene_hz` for the 3D scene, `plot_hz` for the plots; None: every message),
decodes only what it logs, and drops the oldest samples of a backlog larger than `max_backlog` (counted in
`stats`). `replay` logs every message of a finished log (no decimation) and sends them as columns
(``rerun.send_columns``, one call per entity and archetype per `COLUMN_ROWS` rows) instead of a log call per
message.
Sim time: stamp_ns - offset, the offset learned from the first ``clock`` message (stamp_ns - sim_ns: zero in
lockstep, the start instant in real time); until then messages are not logged (counted as ``early``).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np
import rerun as rr

from ops import analysis as an
from ops.monitor_scene import Geometry, geometry_from_scenario, local_capsule, local_thrusters
from ops.monitor_sink import close_recording, default_sink, open_recording, parse_sink

NODE = "monitor"
"""The live monitor's liveliness token is ``aiauv/<run>/alive/monitor`` (`bus.keys.alive_key`)."""


class _Stamp(msgspec.Struct):
    header: dict = msgspec.field(default_factory=dict)
    tick: int = -1
    sim_ns: int | None = None


_stamp = msgspec.json.Decoder(_Stamp)
_full = msgspec.json.Decoder()


@dataclass
class Stats:
    """What the monitor did. ``int(stats)`` is the exit status of a monitoring session (0: it ran)."""

    received: int = 0
    logged: int = 0
    decimated: int = 0
    dropped_backlog: int = 0
    malformed: int = 0
    early: int = 0
    by_topic: dict[str, int] = field(default_factory=dict)

    def __int__(self) -> int:
        return 0


def _names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}{i + 1}" for i in range(n)]


class Monitor:
    """Messages in, Rerun log calls out (see the module docstring)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        geometry: Geometry | None = None,
        *,
        scene_hz: float | None = 20.0,
        plot_hz: float | None = 50.0,
        arrow_m_per_n: float = 0.01,
        offset_ns: int | None = None,
        max_backlog: int = 5000,
        infer_geometry: bool = True,
    ):
        for name, v in (("scene_hz", scene_hz), ("plot_hz", plot_hz), ("arrow_m_per_n", arrow_m_per_n)):
            if v is None and name != "arrow_m_per_n":
                continue
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"monitor {name} must be a positive number, got {v!r}")
        self.rec, self.geometry = rec, geometry
        self.scene_dt = 0.0 if scene_hz is None else 1.0 / scene_hz
        self.plot_dt = 0.0 if plot_hz is None else 1.0 / plot_hz
        self.arrow = arrow_m_per_n
        self.offset_ns, self.max_backlog, self.infer_geometry = offset_ns, max_backlog, infer_geometry
        self.stats = Stats()
        self.stopped = False
        self._last: dict[str, float] = {}
        self._truth: dict[int, dict] = {}
        self._tel: dict[int, dict] = {}
        self._static_done = False
        self._tick = 0
        self._geometry_logged: Geometry | None = None

    # ------------------------------------------------------------------ intake

    def handle_batch(self, items: list[tuple[str, bytes]]) -> None:
        """Handle many (suffix, payload); when more than `max_backlog` are pending, the oldest are dropped."""
        if len(items) > self.max_backlog:
            self.stats.dropped_backlog += len(items) - self.max_backlog
            items = items[-self.max_backlog :]
        for suffix, payload in items:
            self.handle(suffix, payload)

    def handle(self, suffix: str, payload: bytes) -> bool:
        """One message; True when something was logged."""
        self.stats.received += 1
        try:
            head = _stamp.decode(payload)
        except msgspec.DecodeError:
            self.stats.malformed += 1
            return False
        stamp = head.header.get("stamp_ns")
        if not isinstance(stamp, int):
            self.stats.malformed += 1
            return False
        if self.offset_ns is None and suffix == "clock" and head.sim_ns is not None:
            self.offset_ns = stamp - head.sim_ns
        if self.offset_ns is None:
            self.stats.early += 1
            return False
        t = (stamp - self.offset_ns) * 1e-9
        self._tick = head.tick if head.tick >= 0 else self._tick
        if suffix == "ops/events":
            return self._log(suffix, payload, t, self._log_event)
        if suffix == "plant/truth":
            scene = self._due("scene", t, self.scene_dt)
            plots = self._due(suffix, t, self.plot_dt)
            if not (scene or plots):
                self.stats.decimated += 1
                return False
            msg = self._decode(payload)
            if msg is None:
                return False
            self._set_time(t)
            if scene:
                self._log_scene(msg)
            if plots:
                self._log_truth_plots(msg)
                self._pair(msg, None)
            self._count(suffix)
            return True
        handler = {
            "controller/telemetry": self._log_telemetry,
            "controller/desired": self._log_desired,
            "driver/command": self._log_driver,
            "mocap/pose": self._log_mocap,
        }.get(suffix)
        if handler is None:
            return False
        if not self._due(suffix, t, self.plot_dt):
            self.stats.decimated += 1
            return False
        return self._log(suffix, payload, t, handler)

    def _due(self, what: str, t: float, dt: float) -> bool:
        if dt <= 0.0:
            return True
        last = self._last.get(what)
        if last is not None and last <= t < last + dt * 0.999:
            return False
        self._last[what] = t
        return True

    def _decode(self, payload: bytes) -> dict | None:
        try:
            return _full.decode(payload)
        except msgspec.DecodeError:
            self.stats.malformed += 1
            return None

    def _log(self, suffix, payload, t, handler) -> bool:
        msg = self._decode(payload)
        if msg is None:
            return False
        self._set_time(t)
        try:
            handler(msg)
        except (KeyError, TypeError, ValueError, IndexError):
            self.stats.malformed += 1
            return False
        self._count(suffix)
        return True

    def _count(self, suffix: str) -> None:
        self.stats.logged += 1
        self.stats.by_topic[suffix] = self.stats.by_topic.get(suffix, 0) + 1

    def _set_time(self, t: float) -> None:
        if not self._static_done:
            self._log_static()
        self.rec.set_time("sim_time", duration=t)
        self.rec.set_time("tick", sequence=self._tick)

    # ------------------------------------------------------------------ logging

    def _emit(self, path: str, kind, **fields) -> None:
        """Log archetype `kind` built from `fields` at `path`: one log call live, a row of a column when the
        stream is a `ColumnStream` (replay)."""
        if isinstance(self.rec, ColumnStream):
            self.rec.emit(path, kind, fields)
        else:
            self.rec.log(path, kind(**fields))

    def _scalars(self, path: str, values) -> None:
        self._emit(path, rr.Scalars, scalars=np.asarray(values, float))

    def _series(self, path: str, names: list[str]) -> None:
        self.rec.log(path, rr.SeriesLines(names=names), static=True)

    def _log_static(self) -> None:
        self._static_done = True
        xyz, euler = ["x", "y", "z"], ["phi", "theta", "psi"]
        for group, names in (("position", xyz), ("orientation", euler), ("joints", _names("q", 8))):
            self._series(f"plots/{group}/state", names)
            self._series(f"plots/{group}/reference", [n + "_d" for n in names])
            self._series(f"plots/error/{group}", ["e_" + n for n in names])
        self._series("plots/sigma/base", ["u", "v", "w", "p", "q", "r"])
        self._series("plots/sigma/joints", _names("q", 8))
        self._series("plots/timing/compute_ms", ["compute"])
        self._series("plots/timing/budget_ms", ["budget"])
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def _log_scene(self, msg: dict) -> None:
        pos = np.asarray(msg["link_position"], float)
        quat = np.asarray(msg["link_quaternion"], float)
        if self.geometry is None and self.infer_geometry:  # the thruster count tells the 2020 from the 2016
            self.infer_geometry = False
            self.geometry = Geometry.from_thruster_count(len(msg.get("thrust") or []))
        g = self.geometry
        if g is None or len(g.lengths) != len(pos):
            self.rec.log("world/links", rr.LineStrips3D([pos], radii=0.05))
            return
        if self._geometry_logged != g:
            self._log_robot_static(g)
        for i in range(len(pos)):
            self._emit(f"world/robot/link{i + 1}", rr.Transform3D, translation=pos[i], quaternion=quat[i])
        thrust = np.asarray(msg.get("thrust") or [], float)
        if g.thruster_link and len(thrust) == len(g.thruster_link):
            for li, (idx, points, dirs) in local_thrusters(g).items():
                self._emit(
                    f"world/robot/link{li + 1}/thrust",
                    rr.Arrows3D,
                    origins=points,
                    vectors=dirs * (thrust[idx] * self.arrow)[:, None],
                    radii=0.01,
                )

    def _log_robot_static(self, g: Geometry) -> None:
        """Each link's capsule, in the link's frame (static: it moves with the link's transform)."""
        self._geometry_logged = g
        for i in range(len(g.lengths)):
            start, q_cap, length = local_capsule(g, i)
            color = (255, 160, 0) if i == g.base else (190, 200, 210)
            self.rec.log(
                f"world/robot/link{i + 1}/capsule",
                rr.Capsules3D(
                    lengths=[length],
                    radii=[g.radii[i]],
                    translations=[start],
                    quaternions=[q_cap],
                    colors=[color],
                    labels=[f"link{i + 1}"],
                ),
                static=True,
            )

    def _log_truth_plots(self, msg: dict) -> None:
        self._scalars("plots/position/state", msg["position"])
        self._scalars("plots/orientation/state", np.degrees(an.euler_zyx(msg["quaternion"])[0]))
        self._scalars("plots/joints/state", np.degrees(msg["q"]))
        if msg.get("thrust"):
            self._scalars("plots/thrusters/actual_n", msg["thrust"])
        self._scalars("plots/joint_torque/actual_nm", msg["joint_torque"])

    def _pair(self, truth: dict | None, tel: dict | None) -> None:
        """Errors (truth - reference) once both halves of a tick have arrived (lockstep ticks match)."""
        if truth is not None:
            self._truth[int(truth["tick"])] = truth
        if tel is not None:
            self._tel[int(tel["tick"])] = tel
        for k in sorted(set(self._truth) & set(self._tel)):
            e = an.tracking_errors([self._truth.pop(k)], [self._tel.pop(k)])
            self._scalars("plots/error/position", e["position"][0])
            self._scalars("plots/error/orientation", np.degrees(e["orientation"][0]))
            self._scalars("plots/error/joints", np.degrees(e["joints"][0]))
        for d in (self._truth, self._tel):  # keep a short memory only
            while len(d) > 8:
                d.pop(min(d))

    def _log_telemetry(self, msg: dict) -> None:
        self._scalars("plots/position/reference", msg["position_d"])
        self._scalars("plots/orientation/reference", np.degrees(an.euler_zyx(msg["quaternion_d"])[0]))
        self._scalars("plots/joints/reference", np.degrees(msg["q_d"]))
        sigma = msg["sigma"]
        self._scalars("plots/sigma/base", sigma[:6])
        self._scalars("plots/sigma/joints", sigma[6:])
        for k in ("k1", "k2"):
            if msg.get(k):
                self._scalars(f"plots/gains/{k}", msg[k])
        self._scalars("plots/timing/compute_ms", [msg.get("compute_ns", 0) * 1e-6])
        self._scalars("plots/timing/budget_ms", [msg.get("budget_ns", 0) * 1e-6])
        ages = msg.get("input_age_ns") or {}
        for name, age in ages.items():
            self._scalars(f"plots/timing/input_age_ms/{name.replace('/', '_')}", [age * 1e-6])
        self._pair(None, msg)

    def _log_desired(self, msg: dict) -> None:
        self._scalars("plots/thrusters/desired_n", msg["thrust"])
        self._scalars("plots/joint_torque/desired_nm", msg["joint_torque"])

    def _log_driver(self, msg: dict) -> None:
        self._scalars("plots/thrusters/command", msg["thruster_command"])
        self._scalars("plots/timing/watchdog", [float(bool(msg.get("watchdog")))])

    def _log_mocap(self, msg: dict) -> None:
        valid = bool(msg["valid"])
        self._scalars("plots/mocap/valid", [float(valid)])
        if not valid:
            self.rec.log("world/mocap", rr.Clear(recursive=False))
            return
        g = self.geometry
        half = [0.5 * g.lengths[g.base], g.radii[g.base], g.radii[g.base]] if g else [0.3, 0.1, 0.1]
        self.rec.log(
            "world/mocap",
            rr.Boxes3D(
                half_sizes=[half],
                centers=[msg["position"]],
                quaternions=[msg["quaternion"]],
                colors=[(255, 160, 0)],
                fill_mode=rr.components.FillMode.MajorWireframe,
            ),
        )

    def _log_event(self, msg: dict) -> None:
        kind = msg.get("kind", "")
        level = {"error": "ERROR", "stall": "ERROR", "fault": "WARN"}.get(kind, "INFO")
        self.rec.log(
            "events", rr.TextLog(f"{kind} {msg.get('node', '')}: {msg.get('text', '')}"[:500], level=level)
        )
        if kind == "stop":
            self.stopped = True


COLUMN_ROWS = 2000
"""Rows per entity and archetype that `ColumnStream` gathers before one ``send_columns``."""


class ColumnStream:
    """Stands in for the RecordingStream while a log is replayed: each `Monitor._emit` becomes a row of its
    entity and archetype at the current times (``set_time``), kept as numpy arrays; every `rows` rows (and at
    `flush`) a group goes out as one ``rerun.send_columns`` call (``Archetype.columns(...).partition``). Other
    logs (static ones, clears, text, boxes) go to the stream at once, at the current times."""

    _ONE_PER_ROW = (rr.Transform3D,)

    def __init__(self, rec: rr.RecordingStream, rows: int = COLUMN_ROWS):
        self.rec, self.rows = rec, rows
        self.times: dict[str, tuple[str, float | int]] = {}
        self.groups: dict[tuple, dict] = {}
        self.sent_calls = 0

    def set_time(self, timeline: str, *, duration: float | None = None, sequence: int | None = None) -> None:
        self.times[timeline] = ("duration", duration) if duration is not None else ("sequence", sequence)

    def log(self, path: str, archetype, static: bool = False) -> None:
        for timeline, (kind, value) in self.times.items():
            self.rec.set_time(timeline, **{kind: value})
        self.rec.log(path, archetype, static=static)

    def emit(self, path: str, kind, fields: dict) -> None:
        arrays = {k: np.asarray(v) for k, v in fields.items()}
        if kind in self._ONE_PER_ROW:
            arrays = {k: a[None] for k, a in arrays.items()}
        count = max((len(a) for a in arrays.values() if a.ndim), default=1)
        arrays = {k: a if a.ndim else np.full(count, a) for k, a in arrays.items()}
        key = (path, kind, tuple(arrays), tuple(self.times))
        g = self.groups.get(key)
        if g is None:
            g = self.groups[key] = {
                "times": {t: [] for t in self.times},
                "fields": {k: [] for k in arrays},
                "lengths": [],
            }
        for timeline, (_, value) in self.times.items():
            g["times"][timeline].append(value)
        for k, a in arrays.items():
            g["fields"][k].append(a)
        g["lengths"].append(count)
        if len(g["lengths"]) >= self.rows:
            self._send(key)

    def _send(self, key: tuple) -> None:
        path, kind = key[0], key[1]
        g = self.groups.pop(key)
        indexes = [
            rr.TimeColumn(t, **{self.times.get(t, ("sequence", 0))[0]: values})
            for t, values in g["times"].items()
        ]
        columns = kind.columns(**{k: np.concatenate(v) for k, v in g["fields"].items()})
        self.rec.send_columns(path, indexes=indexes, columns=columns.partition(g["lengths"]), strict=True)
        self.sent_calls += 1

    def flush(self) -> None:
        for key in list(self.groups):
            self._send(key)


def replay(
    mcap_path: str | Path,
    sink=None,
    target: str = "",
    geometry: Geometry | None = None,
    *,
    columns: bool = True,
    **monitor_kw,
) -> Stats:
    """Send a finished (or killed writer's) MCAP to Rerun; returns the monitor's counts. Without a sink:
    spawn a viewer with a display, else save ``<mcap>.rrd`` beside the log. Every message is logged (no
    decimation unless `scene_hz`/`plot_hz` are given), sent as columns (`ColumnStream`; ``columns=False``:
    one log call per message, as live)."""
    mcap_path = Path(mcap_path)
    log = an.read_mcap(mcap_path)
    rrd = mcap_path.with_suffix(".rrd")
    sink = parse_sink(sink, target, rrd) if sink is not None else default_sink(rrd)
    clocks = log.get("clock")
    offset = (clocks[0]["header"]["stamp_ns"] - clocks[0]["sim_ns"]) if clocks else an.start_ns(log)
    rec = open_recording(log.run_id or mcap_path.stem, sink)
    monitor_kw.setdefault("scene_hz", None)
    monitor_kw.setdefault("plot_hz", None)
    stream = ColumnStream(rec) if columns else rec
    mon = Monitor(stream, geometry, offset_ns=offset, **monitor_kw)
    enc = msgspec.json.Encoder()
    items = sorted(
        ((m["header"]["stamp_ns"], s, m) for s, msgs in log.topics.items() for m in msgs), key=lambda x: x[0]
    )
    for _, suffix, m in items:
        mon.handle(suffix, enc.encode(m))
    if columns:
        stream.flush()
    close_recording(rec)
    return mon.stats


def attach(
    run_id: str,
    sink=None,
    target: str = "",
    scenario: dict | None = None,
    *,
    duration_s: float | None = None,
    stop: threading.Event | None = None,
    bus_config=None,
    rrd_default: str | Path | None = None,
    live_timeout_s: float | None = None,
    **monitor_kw,
) -> Stats:
    """Follow a live run (``aiauv/<run_id>/**``) until its ``stop`` event, `duration_s` of wall time, or
    `stop` is set. Uses the bus's passive subscription; the Zenoh callback only queues. The token
    ``alive/monitor`` is declared once subscribed (so a start barrier that waits for it guarantees the monitor
    misses nothing, as for the recorder) and undeclared when it stops listening.

    With `live_timeout_s` (`ops monitor` from outside): ValueError when no node of the run holds a liveliness
    token within that time (a mistyped or finished run), and the monitor stops once every node's token is gone
    (a run that ended without its stop event, e.g. its launcher was killed)."""
    from bus import keys
    from bus.lifecycle import Liveliness, PassiveSubscriber
    from bus.session import open_session, resolve

    keys.check_run_id(run_id)
    scenario = scenario or {}
    rrd = rrd_default or f"{run_id}.rrd"
    sink = parse_sink(sink, target, rrd) if sink is not None else default_sink(rrd)
    geometry = geometry_from_scenario(scenario) if scenario else None
    rec = open_recording(run_id, sink)
    mon = Monitor(rec, geometry, **monitor_kw)
    prefix = keys.run_prefix(run_id) + "/"
    stop = stop or threading.Event()
    end = time.monotonic() + duration_s if duration_s is not None else None
    config = bus_config or resolve(scenario.get("bus"))
    with open_session(config, "monitor") as session:

        def others(alive: set[str]) -> bool:
            return bool(alive - {NODE})

        live = Liveliness(session, run_id) if live_timeout_s is not None else None
        if live is not None and not live.wait(others, live_timeout_s):
            live.close()
            close_recording(rec)
            raise ValueError(
                f"run {run_id!r} is not live: no node of it answered within {live_timeout_s:g} s "
                "(a mistyped run id, or a run that has finished: `ops replay RUN/run.mcap`)"
            )
        sub = PassiveSubscriber(session, run_id)
        token = None
        try:
            token = session.liveliness().declare_token(keys.alive_key(run_id, NODE))
            while not stop.is_set() and not mon.stopped and (end is None or time.monotonic() < end):
                if live is not None and not others(live.alive()):
                    break  # every node of the run is gone
                first = sub.get(0.05)
                if first is None:
                    continue
                batch = [first, *sub.drain()]
                mon.handle_batch([(k[len(prefix) :], p) for k, p, _ in batch if k.startswith(prefix)])
        finally:
            if token is not None:
                token.undeclare()
            if live is not None:
                live.close()
            sub.close()
    close_recording(rec)
    return mon.stats


def main(argv: list[str] | None = None) -> int:
    """``python -m ops.monitor --run-id ID [--scenario RESOLVED.json] [--rerun spawn|connect URL|save PATH]``
    (or ``--replay FILE.mcap``). Stops on the run's stop event, SIGTERM or SIGINT, and flushes the sink."""
    p = argparse.ArgumentParser(prog="python -m ops.monitor", description=__doc__.splitlines()[0])
    p.add_argument("--run-id")
    p.add_argument("--scenario", help="the resolved scenario JSON of the run")
    p.add_argument("--rerun", nargs="+", metavar="SINK", help="spawn | connect [URL] | save PATH")
    p.add_argument("--replay", metavar="FILE.mcap", help="send a finished log instead of following a run")
    p.add_argument("--duration", type=float, help="stop after this many seconds (wall)")
    p.add_argument(
        "--plot-hz",
        type=float,
        help="plots logged at most this often (sim time; default 50 Hz live, every message in a replay)",
    )
    p.add_argument("--scene-hz", type=float, help="3D scene logged at most this often (default 20 Hz live)")
    args = p.parse_args(argv)
    try:
        sink = args.rerun or None
        rates = {k: v for k, v in (("plot_hz", args.plot_hz), ("scene_hz", args.scene_hz)) if v is not None}
        if args.replay:
            stats = replay(args.replay, sink, **rates)
        else:
            if not args.run_id:
                raise ValueError("--run-id is required (or --replay FILE.mcap)")
            scenario = json.loads(Path(args.scenario).read_text()) if args.scenario else {}
            stop = threading.Event()
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, lambda *_: stop.set())
            rrd = Path(args.scenario).parent / "run.rrd" if args.scenario else None
            stats = attach(
                args.run_id,
                sink,
                scenario=scenario,
                duration_s=args.duration,
                stop=stop,
                rrd_default=rrd,
                **rates,
            )
    except (ValueError, OSError) as exc:
        print(f"ops.monitor: {exc}", file=sys.stderr)
        return 2
    print(
        f"ops.monitor: {stats.received} received, {stats.logged} logged, {stats.decimated} decimated, "
        f"{stats.dropped_backlog} dropped (backlog), {stats.malformed} malformed, {stats.early} early"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
