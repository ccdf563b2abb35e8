"""ops.progress: the run's progress from its stream, shown as a rich bar on a terminal and as plain lines
(rate-limited, the last one always) on a pipe."""

from __future__ import annotations

import io
import re

from bus import codec
from bus import messages as bm
from ops.progress import Display, Progress


def _progress(sim_ticks: int) -> Progress:
    p = Progress(duration_s=2.0)
    p.started_wall = 0.0
    for k in range(sim_ticks):
        p.feed("clock", codec.encode(bm.ClockTick(tick=k, sim_ns=k * 10_000_000)))
    return p


def test_a_pipe_gets_plain_lines_at_most_every_period_and_the_last_one():
    out = io.StringIO()
    d = Display(out, plain_every_s=3600.0)
    assert not d.terminal  # a StringIO is no terminal
    p = _progress(50)
    d.show(p)
    d.show(_progress(80))  # within the period: nothing
    d.show(_progress(101), final=True)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "\x1b" not in out.getvalue()
    assert lines[0].startswith("[") and " 0.49/2 s" in lines[0] and " 1.00/2 s" in lines[1]


def test_a_terminal_gets_a_bar_redrawn_in_place():
    out = io.StringIO()
    d = Display(out, terminal=True)
    d.show(_progress(50))
    d.show(_progress(101), final=True)
    text = out.getvalue()
    assert "\x1b[" in text  # drawn with terminal control codes, in place
    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", text)
    assert "0.49/2 s" in plain and "1.00/2 s" in plain and "RTF" in plain
    assert "━" in plain  # rich's bar
