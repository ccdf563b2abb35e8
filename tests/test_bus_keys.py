"""bus.keys: the key space, run-id validation, and isolation of two runs on one machine (real Zenoh)."""

import time

import pytest
from waiting import subscribed

from bus import keys
from bus.codec import encode
from bus.lifecycle import Outlet, PassiveSubscriber
from bus.messages import ClockTick, Header
from bus.session import launcher_configs, open_session


def test_key_layout():
    assert keys.key("r1", "plant/truth") == "aiauv/r1/plant/truth"
    assert keys.alive_key("r1", "controller") == "aiauv/r1/alive/controller"
    assert keys.run_prefix("r-2.b_3") == "aiauv/r-2.b_3"
    assert keys.run_all("r1") == "aiauv/r1/**"
    assert keys.split("r1", "aiauv/r1/driver/command") == "driver/command"
    with pytest.raises(ValueError, match="not under"):
        keys.split("r1", "aiauv/r10/driver/command")


@pytest.mark.parametrize("bad", ["", "a/b", "*", "r*", "**", "a b", "r$1", "r?", "r#", None, 3])
def test_bad_run_ids_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="run id"):
        keys.key(bad, "clock")


@pytest.mark.parametrize("bad", ["", "plant/", "/truth", "plant/*", "a//b", "x y"])
def test_bad_suffixes_and_node_names(bad):
    with pytest.raises(ValueError, match="not valid"):
        keys.key("r1", bad)
    with pytest.raises(ValueError):
        keys.alive_key("r1", bad or "a/b")


def test_two_runs_on_one_machine_never_see_each_other():
    hub, node = launcher_configs()
    with open_session(hub) as s_hub, open_session(node) as s_a, open_session(node) as s_b:
        rec = {run: PassiveSubscriber(s_hub, run) for run in ("runA", "runAB", "runB")}
        outs = {"runA": Outlet(s_a, "runA", "plant"), "runB": Outlet(s_b, "runB", "plant")}
        for s, run in ((s_a, "runA"), (s_b, "runB")):
            subscribed(s, f"aiauv/{run}/clock")  # the hub's subscription is known where the puts are made
        for k in range(20):
            for run, out in outs.items():
                out.publish("clock", ClockTick(tick=k, sim_ns=k * 10_000_000 + (run == "runB")), k)
        got = {}
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and sum(len(v) for v in got.values()) < 40:
            for run, sub in rec.items():
                got.setdefault(run, []).extend(sub.drain())
            time.sleep(0.01)
        for sub in rec.values():
            sub.close()
        for out in outs.values():
            out.close()
    assert [key for key, _, _ in got["runA"]] == ["aiauv/runA/clock"] * 20
    assert [key for key, _, _ in got["runB"]] == ["aiauv/runB/clock"] * 20
    assert got["runAB"] == []  # a run id that is a prefix of another's sees nothing
    # the bytes are exactly the publisher's (header filled: seq, stamp, source)
    assert got["runB"][3][1] == encode(
        ClockTick(tick=3, sim_ns=30_000_001, header=Header(seq=3, stamp_ns=3, source="plant"))
    )
