"""The progress of a live run, from its stream (the `ops run` progress bar; issue 5): sim time, real-time
factor, and the position/orientation error of truth (``plant/truth``) against the controller's reference
(``controller/telemetry`` ``position_d``/``quaternion_d``) at the same tick. Truth and telemetry payloads are
kept raw (their tick read from the bytes) and decoded only when the line is drawn (~10 Hz), so following a
5x-real-time lockstep run costs the launcher little. Pure logic, no Zenoh."""

from __future__ import annotations

import math
import time

import msgspec
import numpy as np

from vehicle.so3 import quaternion_angle


class _Clock(msgspec.Struct):
    tick: int = 0
    sim_ns: int = 0


class _Event(msgspec.Struct):
    kind: str = ""
    node: str = ""
    text: str = ""


class _Truth(msgspec.Struct):
    tick: int = 0
    position: list[float] = []
    quaternion: list[float] = []


class _Tele(msgspec.Struct):
    tick: int = 0
    position_d: list[float] = []
    quaternion_d: list[float] = []


_dec_clock = msgspec.json.Decoder(_Clock)
_dec_event = msgspec.json.Decoder(_Event)
_dec_truth = msgspec.json.Decoder(_Truth)
_dec_tele = msgspec.json.Decoder(_Tele)


class Progress:
    """Run progress from the stream: sim time, real-time factor, position/orientation error of truth against
    the controller's reference at the same tick (both sampled, not decoded per message)."""

    def __init__(self, duration_s: float):
        self.duration_s = duration_s
        self.sim_s = 0.0
        self.ticks = 0
        self.last_progress_wall = time.monotonic()
        self.started_wall: float | None = None
        self.truth: dict[int, bytes] = {}
        self.tele: dict[int, bytes] = {}
        self.position_error_m = math.nan
        self.orientation_error_deg = math.nan
        self.events: list[_Event] = []
        self.messages = 0

    def feed(self, suffix: str, payload: bytes) -> None:
        self.messages += 1
        if suffix == "clock":
            try:
                c = _dec_clock.decode(payload)
            except msgspec.DecodeError:
                return
            sim = c.sim_ns * 1e-9
            if sim > self.sim_s or c.tick > self.ticks:
                self.last_progress_wall = time.monotonic()
            self.sim_s = max(self.sim_s, sim)
            self.ticks = max(self.ticks, c.tick)
        elif suffix == "plant/truth":
            self._keep(self.truth, payload)
        elif suffix == "controller/telemetry":
            self._keep(self.tele, payload)
        elif suffix == "ops/events":
            try:
                self.events.append(_dec_event.decode(payload))
            except msgspec.DecodeError:
                pass

    @staticmethod
    def _keep(store: dict[int, bytes], payload: bytes) -> None:
        # the tick is read cheaply from the last '"tick":' in the JSON; decoded only when displayed
        i = payload.rfind(b'"tick":')
        if i < 0:
            return
        j = i + 7
        k = j
        while k < len(payload) and payload[k : k + 1].isdigit():
            k += 1
        if k == j:
            return
        store[int(payload[j:k])] = payload
        if len(store) > 256:
            for t in sorted(store)[:128]:
                del store[t]

    def update_errors(self) -> None:
        common = set(self.truth) & set(self.tele)
        if not common:
            return
        t = max(common)
        try:
            tr, te = _dec_truth.decode(self.truth[t]), _dec_tele.decode(self.tele[t])
        except msgspec.DecodeError:
            return
        if len(tr.position) == 3 and len(te.position_d) == 3:
            self.position_error_m = float(np.linalg.norm(np.subtract(tr.position, te.position_d)))
        if len(tr.quaternion) == 4 and len(te.quaternion_d) == 4:
            self.orientation_error_deg = math.degrees(quaternion_angle(tr.quaternion, te.quaternion_d))

    def line(self, width: int = 24) -> str:
        frac = min(1.0, self.sim_s / self.duration_s) if self.duration_s > 0 else 1.0
        n = int(frac * width)
        wall = time.monotonic() - self.started_wall if self.started_wall else 0.0
        rtf = self.sim_s / wall if wall > 0 else 0.0
        err = ""
        if not math.isnan(self.position_error_m):
            err = f"  |e_p| {self.position_error_m * 100:6.2f} cm"
        if not math.isnan(self.orientation_error_deg):
            err += f"  |e_o| {self.orientation_error_deg:5.2f} deg"
        return f"[{'#' * n}{'.' * (width - n)}] {self.sim_s:7.2f}/{self.duration_s:g} s  RTF {rtf:5.2f}x{err}"


class Display:
    """Where a run's progress goes: on a terminal a bar drawn by `rich` (sim time of the duration, real-time
    factor, the errors of `Progress.line`), redrawn in place; on a pipe or a file, `Progress.line` as a plain
    line every `plain_every_s` seconds and once at the end (logs and CI keep readable text).
    ``show(progress)`` while running, ``show(progress, final=True)`` once at the end."""

    def __init__(self, out, plain_every_s: float = 2.0, terminal: bool | None = None):
        self.out, self.plain_every_s = out, plain_every_s
        self.terminal = getattr(out, "isatty", lambda: False)() if terminal is None else terminal
        self._last_plain = -math.inf
        self._bar = None
        self._task = None

    def _start_bar(self, duration_s: float) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
        from rich.progress import Progress as RichProgress

        self._bar = RichProgress(
            TextColumn("[bold]sim"),
            BarColumn(),
            TextColumn("{task.completed:7.2f}/{task.total:g} s"),
            TextColumn("RTF {task.fields[rtf]:5.2f}x{task.fields[err]}"),
            TimeElapsedColumn(),
            console=Console(file=self.out, force_terminal=True),
            transient=False,
            auto_refresh=False,
        )
        self._bar.start()
        self._task = self._bar.add_task("run", total=max(duration_s, 1e-9), rtf=0.0, err="")

    def show(self, progress: Progress, final: bool = False) -> None:
        if self.terminal:
            if self._bar is None:
                self._start_bar(progress.duration_s)
            wall = time.monotonic() - progress.started_wall if progress.started_wall else 0.0
            err = ""
            if not math.isnan(progress.position_error_m):
                err = f"  |e_p| {progress.position_error_m * 100:6.2f} cm"
            if not math.isnan(progress.orientation_error_deg):
                err += f"  |e_o| {progress.orientation_error_deg:5.2f} deg"
            self._bar.update(
                self._task,
                completed=min(progress.sim_s, progress.duration_s),
                rtf=progress.sim_s / wall if wall > 0 else 0.0,
                err=err,
            )
            self._bar.refresh()
            if final:
                self._bar.stop()
                self._bar = None
            return
        now = time.monotonic()
        if final or now - self._last_plain >= self.plain_every_s:
            self.out.write(progress.line() + "\n")
            self.out.flush()
            self._last_plain = now
