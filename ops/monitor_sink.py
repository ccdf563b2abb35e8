"""Where the Rerun monitor's recording goes (`ops.monitor`): the sink ("spawn" a viewer, "connect" to one,
"save" an .rrd), parsed from the command line, and the recording stream opened on it with the blueprint."""

from __future__ import annotations

import os
from pathlib import Path

import rerun as rr

from ops.monitor_scene import blueprint

APP_ID = "aiauv_rig"


def parse_sink(spec, target: str = "", default_rrd: str | Path | None = None) -> tuple[str, str]:
    """``"spawn"``, ``"connect [URL]"``, ``"save [PATH]"`` (a string or a list of words; `target` may carry
    the second word) -> (mode, target). ``save`` without a path saves to `default_rrd`."""
    words = spec.split() if isinstance(spec, str) else [str(w) for w in spec]
    words += [str(target)] if target else []
    if not words or words[0] not in ("spawn", "connect", "save") or len(words) > 2:
        raise ValueError(f"rerun sink {spec!r} is not one of: spawn | connect [URL] | save PATH")
    mode, target = words[0], words[1] if len(words) == 2 else ""
    if mode == "save" and not target:
        if default_rrd is None:
            raise ValueError("rerun sink 'save' needs a path to an .rrd file")
        target = str(default_rrd)
    if mode == "spawn" and target:
        raise ValueError(f"rerun sink 'spawn' takes no argument, got {target!r}")
    return mode, target


def default_sink(rrd_path: str | Path) -> tuple[str, str]:
    """Spawn a viewer when there is a display, else save to `rrd_path` (headless default)."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "spawn", ""
    return "save", str(rrd_path)


def open_recording(run_id: str, sink: tuple[str, str]) -> rr.RecordingStream:
    """A RecordingStream for `run_id` sent to `sink` with the blueprint."""
    mode, target = sink
    rec = rr.RecordingStream(APP_ID, recording_id=run_id)
    if mode == "save":
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        rec.save(target, default_blueprint=blueprint())
    elif mode == "connect":
        rec.connect_grpc(target or None, default_blueprint=blueprint())
    elif mode == "spawn":
        rec.spawn(default_blueprint=blueprint())
    else:
        raise ValueError(f"unknown rerun sink mode {mode!r}")
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    rec.flush(timeout_sec=10.0)
    rec.disconnect()
