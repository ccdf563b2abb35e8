"""bus.perf: the runner's counters and its timeline trace."""

import numpy as np
import pytest

from bus.perf import TRACE_COLUMNS, TRACE_ENV, Perf, Timeline


def test_perf_summary_separates_on_tick_from_the_whole_compute():
    p = Perf()
    assert p.summary()["compute_p50_ns"] == 0  # no tick yet: zeros, not an error
    for k in range(100):
        p.on_tick_ns.append(1000 + k)
        p.compute_ns.append(5000 + k)
    s = p.summary()
    assert s["on_tick_p50_ns"] == int(np.percentile(np.arange(1000, 1100), 50))
    assert s["compute_p50_ns"] == int(np.percentile(np.arange(5000, 5100), 50))
    assert s["compute_max_ns"] == 5099
    assert s["on_tick_p99_ns"] < s["compute_p99_ns"]


def test_timeline_trace_rows_and_file(tmp_path):
    """Timeline: off without a directory; rows of TRACE_COLUMNS written as <dir>/<node>.npy."""
    off = Timeline.from_env({})
    off.add(*range(len(TRACE_COLUMNS)))
    off.save("x")
    assert not off.enabled and not list(tmp_path.iterdir())
    on = Timeline.from_env({TRACE_ENV: str(tmp_path)})
    on.add(*range(len(TRACE_COLUMNS)))
    on.add(*range(10, 10 + len(TRACE_COLUMNS)))
    with pytest.raises(ValueError, match="values"):
        on.add(1, 2)
    on.save("plant")
    rows = np.load(tmp_path / "plant.npy")
    assert rows.shape == (2, len(TRACE_COLUMNS)) and rows[1, 0] == 10 and rows.dtype == np.int64
