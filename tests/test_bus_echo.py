"""bus.echo: an operator's process prints the decoded messages of one run, and only that run."""

import json
import os
import subprocess
import sys
import time

from bus.echo import format_sample
from bus.lifecycle import Outlet
from bus.messages import ClockTick
from bus.session import env_for, launcher_configs, open_session


def test_echo_prints_decoded_messages_of_its_run():
    hub, node = launcher_configs()
    with open_session(hub) as s_hub:
        env = dict(os.environ, **env_for(node))
        p = subprocess.Popen(
            [sys.executable, "-m", "bus.echo", "echo1", "--count", "3", "--timeout-s", "15"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        out = Outlet(s_hub, "echo1", "plant")
        other = Outlet(s_hub, "echo2", "plant")
        try:
            deadline = time.monotonic() + 15
            k = 0
            while p.poll() is None and time.monotonic() < deadline:
                other.publish("clock", ClockTick(tick=k, sim_ns=0), 0)
                out.publish("clock", ClockTick(tick=k, sim_ns=k * 10), k)
                k += 1
                time.sleep(0.02)
            stdout, _ = p.communicate(timeout=10)
        finally:
            p.kill()
            out.close()
            other.close()
    lines = [json.loads(s) for s in stdout.splitlines()]
    assert p.returncode == 0 and len(lines) == 3
    assert all(ln["key"] == "aiauv/echo1/clock" for ln in lines)
    ticks = [ln["msg"]["tick"] for ln in lines]
    assert ticks == sorted(ticks) and all(ln["msg"]["sim_ns"] == ln["msg"]["tick"] * 10 for ln in lines)
    assert lines[0]["msg"]["header"]["source"] == "plant"


def test_undecodable_sample_is_printed_as_an_error_line():
    line = json.loads(format_sample("echo1", "aiauv/echo1/clock", b"{broken", 5))
    assert line["key"] == "aiauv/echo1/clock" and "msg" not in line
    assert line["error"].startswith("aiauv/echo1/clock: ") and "malformed" in line["error"]
    line = json.loads(format_sample("echo1", "aiauv/echo1/plant/extra", b"{}", 5))
    assert "unknown topic" in line["error"]
