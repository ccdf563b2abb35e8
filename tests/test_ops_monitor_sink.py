"""ops.monitor_sink: the Rerun sink of the monitor (parsing, the headless default, a saved recording)."""

import pytest
import rerun as rr

from ops import monitor_sink as sink


def test_sinks_are_parsed_and_headless_defaults_to_save(monkeypatch, tmp_path):
    assert sink.parse_sink("spawn") == ("spawn", "")
    assert sink.parse_sink(["connect", "rerun+http://127.0.0.1:9876/proxy"])[1].startswith("rerun+http")
    assert sink.parse_sink("connect") == ("connect", "")
    assert sink.parse_sink(["save", "a.rrd"]) == ("save", "a.rrd")
    for bad in ("save", "show", "spawn now", ""):
        with pytest.raises(ValueError, match="sink"):
            sink.parse_sink(bad)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert sink.default_sink(tmp_path / "x.rrd") == ("save", str(tmp_path / "x.rrd"))


def test_a_saved_recording_is_a_verifiable_rrd(tmp_path):
    path = tmp_path / "sub" / "run.rrd"
    rec = sink.open_recording("run-1", ("save", str(path)))
    rec.log("x", rr.Scalars(1.0))
    sink.close_recording(rec)
    assert path.stat().st_size > 0 and path.read_bytes()[:4] == b"RRF2"
    with pytest.raises(ValueError, match="mode"):
        sink.open_recording("run-1", ("print", ""))
