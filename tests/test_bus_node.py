"""bus.node: the runner in real processes on real Zenoh (loopback): lockstep determinism with exact counts,
stall detection, the start barrier, stop on an event and on SIGTERM, real-time skipping, malformed inputs."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from waiting import collect, subscribed, until

from bus.codec import decode
from bus.lifecycle import Control, PassiveSubscriber
from bus.messages import NQ, ClockTick, OpsEvent, RobotSensors
from bus.node import EXIT_STALL, Runner
from bus.session import env_for, launcher_configs

pytestmark = pytest.mark.slow
TOY_CHAIN = str(Path(__file__).with_name("toy_chain.py"))
NODES = ["plant", "controller", "driver"]


def spawn(run_id, node_cfg, roles=NODES, *args):
    env = dict(os.environ, **env_for(node_cfg))
    return [
        subprocess.Popen(
            [sys.executable, TOY_CHAIN, role, "--run-id", run_id, *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for role in roles
    ]


def finish(procs, timeout=30):
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=timeout)
        report = json.loads(stdout.strip().splitlines()[-1]) if stdout.strip() else None
        out.append((p.returncode, report, stderr))
    return out


def events_of(samples):
    return [decode(OpsEvent, p) for k, p, _ in samples if k.endswith("/ops/events")]


def lockstep_run(run_id, seed, ticks=150):
    hub, node = launcher_configs()
    with Control(run_id, hub) as ctl:
        procs = spawn(run_id, node, NODES, "--ticks", str(ticks), "--seed", str(seed))
        try:
            ctl.wait_for(NODES, 20)
            ctl.start(NODES, delay_s=0.0)
            results = finish(procs)
        finally:
            for p in procs:
                p.kill()
        assert ctl.wait_gone(NODES, 5), ctl.alive()
    return {r["node"]: (code, r) for code, r, _ in results}


def test_lockstep_chain_is_deterministic_with_exact_counts():
    a = lockstep_run("det_a", seed=1)
    b = lockstep_run("det_b", seed=1)
    c = lockstep_run("det_c", seed=2)
    for name in NODES:
        code, r = a[name]
        assert code == 0 and r["ticks"] == 150 and r["first"] == [0] and r["last"] == [149]
        assert r["perf"]["malformed"] == 0 and r["perf"]["ticks_skipped"] == 0
        assert all(n == 150 for topic, n in r["seq"].items() if topic != "ops/events")
        assert r["digest"] == b[name][1]["digest"]  # same seed: the same bytes in and out, at every node
    assert a["plant"][1]["digest"] != c["plant"][1]["digest"]  # the seed matters
    assert a["driver"][1]["digest"] != c["driver"][1]["digest"]


def test_missing_node_is_reported_as_a_stall_and_exits_non_zero():
    hub, node = launcher_configs()
    with Control("stall", hub) as ctl:
        sub = PassiveSubscriber(ctl.session, "stall")
        procs = spawn("stall", node, ["plant", "controller"], "--lockstep-timeout-s", "0.5")
        ctl.wait_for(["plant", "controller"], 20)
        ctl.start(["plant", "controller"], delay_s=0.0)
        results = finish(procs)
        got = collect(
            sub,
            lambda g: len({e.node for e in events_of(g) if e.kind == "stall"}) >= 2,
            what="a stall event from each node",
        )
        evs = [e for e in events_of(got) if e.kind == "stall"]
    codes = {r["node"]: code for code, r, _ in results}
    assert codes == {"plant": EXIT_STALL, "controller": EXIT_STALL}
    plant = [e for e in evs if e.node == "plant"]
    assert len(plant) == 1 and "driver/command tick 0" in plant[0].text
    ctrl = [e for e in evs if e.node == "controller"]
    assert len(ctrl) == 1 and "robot/sensors tick 1" in ctrl[0].text and ctrl[0].tick == 1


def test_start_barrier_stop_event_and_sigterm():
    hub, node = launcher_configs()
    with Control("life", hub) as ctl:
        sub = PassiveSubscriber(ctl.session, "life")
        procs = spawn("life", node, NODES)  # lockstep, no duration: runs until stopped
        rt = spawn("life", node, ["plant"], "--mode", "realtime", "--run-id", "life_rt")[0]
        try:
            with pytest.raises(TimeoutError, match="nobody"):
                ctl.wait_for(["nobody", "driver"], 0.2)
            alive = ctl.wait_for(NODES, 20)
            assert alive == set(NODES)
            time.sleep(0.3)  # a window for anything published too early to arrive
            before = [k for k, _, _ in sub.drain() if not k.endswith("ops/events")]
            assert before == []  # alive, but nothing published before the start event
            ctl.start(NODES, delay_s=0.0)
            collect(sub, lambda g: sum(k.endswith("/clock") for k, _, _ in g) > 20, what="20 clock ticks")
            ctl.stop()
            results = finish(procs, timeout=10)
            assert [code for code, _, _ in results] == [0, 0, 0]
            assert all(r["stop_reason"] == "stop event" for _, r, _ in results)
            assert ctl.wait_gone(NODES, 5)
        finally:
            for p in procs:
                p.kill()
        # SIGTERM: a real-time node on its own run id, started, then terminated
        with Control("life_rt", session=ctl.session) as ctl_rt:
            ctl_rt.wait_for(["plant"], 20)
            rt_sub = PassiveSubscriber(ctl.session, "life_rt", "aiauv/life_rt/clock")
            ctl_rt.start(["plant"], delay_s=0.0)
            seen = collect(rt_sub, lambda g: len(g) >= 10, what="10 real-time clock ticks")
            rt.send_signal(signal.SIGTERM)
            code, report, _ = finish([rt], timeout=30)[0]
            rt_sub.close()
            assert code == 0 and report["stop_reason"] == "SIGTERM"
            # every tick up to the last one run was run or skipped (and counted), and at least those seen ran
            assert report["ticks"] >= len(seen)
            assert report["ticks"] + report["perf"]["ticks_skipped"] == report["last"][0] + 1
            # real time runs SCHED_FIFO (bus.realtime_priority, default 10) where the process may
            assert report["perf"]["sched_priority"] == (10 if os.geteuid() == 0 else 0)
            assert ctl_rt.wait_gone(["plant"], 5) and ctl_rt.alive() == set()


def test_real_time_overrun_skips_ticks_and_counts_them():
    hub, node = launcher_configs()
    with Control("over", hub) as ctl:
        p = spawn(
            "over", node, ["controller"], "--mode", "realtime", "--ticks", "100", "--overrun-s", "0.025"
        )[0]
        ctl.wait_for(["controller"], 20)
        ctl.start(["controller"], delay_s=0.05)
        code, r, _ = finish([p])[0]
    assert code == 0
    perf = r["perf"]
    seen = f"ticks {r['ticks']}, perf {perf}, stop {r['stop_reason']!r}"  # in any failure's message
    assert r["stop_reason"] == "duration", seen
    # one tick per >= 25 ms of work over the 1 s run: at most 100 / 2.5 (+1); a busy host runs fewer
    assert 1 <= r["ticks"] <= 42, seen
    # every tick of the run was either done or skipped, whatever tick the clock jumped to at the end
    assert r["ticks"] + perf["ticks_skipped"] == 100, seen
    assert perf["deadline_misses"] == r["ticks"], seen  # every tick's work overran the next deadline
    assert perf["compute_p50_ns"] > 24e6, seen


class Echoer:
    name = "echoer"
    rate_hz = 100.0
    subscriptions = {"robot/sensors": RobotSensors}
    publications = {}
    gates = []

    def __init__(self):
        self.seen = 0

    def on_tick(self, tick, t, inputs):
        self.seen += len(inputs.new["robot/sensors"])
        return {}


def test_malformed_input_is_counted_reported_once_and_survived():
    hub, node = launcher_configs()
    with Control("bad", hub) as ctl:
        sub = PassiveSubscriber(ctl.session, "bad")
        logic = Echoer()
        runner = Runner(logic, "bad", "realtime", bus=node, wait_start=False)
        th = threading.Thread(target=runner.run)
        th.start()
        ctl.wait_for(["echoer"], 10)
        subscribed(ctl.session, "aiauv/bad/robot/sensors")
        for payload in (b"{not json", b'{"tick": 1}', b"[]"):
            ctl.session.put("aiauv/bad/robot/sensors", payload)
        good = RobotSensors(tick=1, sample_ns=0, quaternion=[0, 0, 0, 1.0], q=[0.0] * NQ)
        ctl.outlet.publish("robot/sensors", good, 0)
        until(lambda: logic.seen >= 1 and runner.perf.malformed >= 3, what="the four samples at the node")
        ctl.stop("echoer")
        th.join(5)
        assert not th.is_alive()
        got = collect(
            sub,
            lambda g: any(e.kind == "info" and e.text.startswith("{") for e in events_of(g)),
            what="the echoer's shutdown counters",
        )
        evs = events_of(got)
    assert runner.perf.malformed == 3 and logic.seen == 1
    # reported once, as kind "info" (kind "error" means a node failed and ends the run)
    errors = [e for e in evs if e.text.startswith("malformed")]
    assert len(errors) == 1 and errors[0].node == "echoer" and errors[0].kind == "info"
    assert "aiauv/bad/robot/sensors" in errors[0].text and "malformed" in errors[0].text
    info = [e for e in evs if e.kind == "info" and e.node == "echoer" and e.text.startswith("{")]
    assert len(info) == 1 and json.loads(info[0].text)["malformed"] == 3


class Ticker:
    name = "ticker"
    rate_hz = 100.0
    subscriptions = {}
    publications = {"clock": ClockTick}
    gates = []

    def on_tick(self, tick, t, inputs):
        return {"clock": ClockTick(tick=tick, sim_ns=round(t * 1e9))}


class HalfRate:
    name = "half"
    rate_hz = 50.0
    subscriptions = {"clock": ClockTick, "ops/control": OpsEvent}
    publications = {}
    gates = [("clock", 0)]

    def __init__(self):
        self.seen = {}

    def on_tick(self, tick, t, inputs):
        self.seen[tick] = (
            [r.msg.tick for r in inputs.new["clock"]],
            [r.msg.kind for r in inputs.new["ops/control"] if r.msg.kind == "arm"],
            inputs.latest["clock"].age_ns,
            t,
        )
        return {}


def test_lockstep_sub_rate_node_and_tick_stamped_events_are_held_to_their_tick():
    hub, node = launcher_configs()
    with Control("rates", hub) as ctl:
        ticker, half = Ticker(), HalfRate()
        runners = [
            Runner(ticker, "rates", "lockstep", tick_hz=100, bus=node, duration_ticks=20),
            Runner(half, "rates", "lockstep", tick_hz=100, bus=node, duration_ticks=20),
        ]
        threads = [threading.Thread(target=r.run) for r in runners]
        for th in threads:
            th.start()
        ctl.wait_for(["ticker", "half"], 10)
        ctl.arm("half", tick=5)  # before the start: must take effect at the node's first tick >= 5
        ctl.start(["ticker", "half"], delay_s=0.0)
        for th in threads:
            th.join(10)
    assert sorted(half.seen) == list(range(0, 20, 2))
    assert half.seen[0][0] == [0] and all(half.seen[k][0] == [k - 1, k] for k in range(2, 20, 2))
    assert [k for k, v in half.seen.items() if v[1]] == [6] and half.seen[6][1] == ["arm"]
    assert all(v[2] == 0 for v in half.seen.values())  # lockstep ages are sim time: the tick's own message
    assert half.seen[8][3] == pytest.approx(0.08)
    with pytest.raises(ValueError, match="divide"):
        Runner(half, "rates", "lockstep", tick_hz=75, bus=node)


class SameTick:
    """Real time: the tick of the latest clock message at each of this node's ticks."""

    name = "controller"
    rate_hz = 100.0
    subscriptions = {"clock": ClockTick}
    publications = {}
    gates = []

    def __init__(self):
        self.lag = []

    def on_tick(self, tick, t, inputs):
        c = inputs["clock"]
        if c is not None and tick >= 10:
            self.lag.append(tick - c.tick)
        return {}


def test_real_time_phases_let_the_next_node_see_this_period():
    """plant_emulator at phase 0 and controller at +2 ms (the default phases): the controller's tick k sees
    the plant's message of tick k; with both at phase 0 it mostly sees tick k - 1 (a whole period old)."""
    import dataclasses

    hub, node = launcher_configs()
    fractions, lags, deadlines = {}, {}, {}
    for label, phase in (("phased", None), ("same", {"plant_emulator": 0.0, "controller": 0.0})):
        cfg = node if phase is None else dataclasses.replace(node, phase_s=phase)
        run_id = f"phase_{label}"
        with Control(run_id, hub) as ctl:
            plant, ctrl = Ticker(), SameTick()
            plant.name = "plant_emulator"
            runners = [
                Runner(plant, run_id, "realtime", bus=cfg, duration_ticks=80),
                Runner(ctrl, run_id, "realtime", bus=cfg, duration_ticks=80),
            ]
            threads = [threading.Thread(target=r.run) for r in runners]
            for th in threads:
                th.start()
            ctl.wait_for(["plant_emulator", "controller"], 10)
            ctl.start(["plant_emulator", "controller"], delay_s=0.1)
            for th in threads:
                th.join(10)
        fractions[label] = np.mean(np.array(ctrl.lag) == 0)
        lags[label] = ctrl.lag
        deadlines[label] = runners[1].clock.deadline_ns(5) - runners[0].clock.deadline_ns(5)
    # the controller never sees a plant tick from its future, and with its deadlines 2 ms after the plant's it
    # sees the plant's message of its own tick more often than at the same phase (how often depends on the
    # host: 90 %+ on a quiet one, benchmarks/bench_realtime.py measures the rig's input ages)
    assert all(min(lags[label]) >= 0 for label in lags), lags
    assert fractions["phased"] > fractions["same"], fractions
    assert deadlines["phased"] == 2_000_000 and deadlines["same"] == 0


class Split:
    """on_tick puts robot/sensors (what the chain waits for); after_tick the clock and, on tick 3, an event:
    the runner must put them after on_tick's output, stamped with the same tick."""

    name = "split"
    rate_hz = 100.0
    subscriptions = {}
    publications = {"robot/sensors": RobotSensors, "clock": ClockTick}
    gates = []

    def __init__(self, bad_at: int | None = None):
        self.bad_at = bad_at
        self.after = []

    def on_tick(self, tick, t, inputs):
        msg = RobotSensors(tick=tick, sample_ns=0, quaternion=[0, 0, 0, 1.0], q=[0.0] * NQ)
        return {"robot/sensors": msg}

    def after_tick(self, tick, t):
        self.after.append(tick)
        if tick == self.bad_at:
            return {"plant/truth": None}
        out = {"clock": ClockTick(tick=tick, sim_ns=round(t * 1e9))}
        if tick == 3:
            out["ops/events"] = OpsEvent(kind="info", node="split", text="after", tick=tick)
        return out


def test_after_tick_outputs_follow_on_ticks_with_the_same_stamp(tmp_path, monkeypatch):
    from bus.perf import TRACE_COLUMNS, TRACE_ENV

    monkeypatch.setenv(TRACE_ENV, str(tmp_path))
    hub, node = launcher_configs()
    with Control("split", hub) as ctl:
        sub = PassiveSubscriber(ctl.session, "split")
        logic = Split()
        runner = Runner(logic, "split", "lockstep", tick_hz=100, bus=node, duration_ticks=8)
        th = threading.Thread(target=runner.run)
        th.start()
        ctl.wait_for(["split"], 10)
        ctl.start(["split"], delay_s=0.0)
        th.join(10)
        assert not th.is_alive()
        samples = collect(sub, lambda g: sum(k.endswith("/clock") for k, _, _ in g) >= 8, what="8 clocks")
        got = [
            (k.rsplit("/", 1)[-1], json.loads(p))
            for k, p, _ in samples
            if not k.endswith(("ops/events", "ops/control")) or json.loads(p)["text"] == "after"
        ]
    assert logic.after == list(range(8))
    data = [(name, m["tick"], m["header"]["stamp_ns"]) for name, m in got]
    expected = []
    for k in range(8):
        expected += [("sensors", k, k * 10_000_000), ("clock", k, k * 10_000_000)]
        if k == 3:
            expected.append(("events", 3, 30_000_000))
    assert data == expected  # per tick: on_tick's put, then after_tick's, one stamp
    s = runner.perf.summary()
    assert s["ticks"] == 8 and s["compute_p50_ns"] >= s["on_tick_p50_ns"] > 0
    rows = np.load(tmp_path / "split.npy")
    assert rows.shape == (8, len(TRACE_COLUMNS)) and list(rows[:, 0]) == list(range(8))
    c = {n: i for i, n in enumerate(TRACE_COLUMNS)}
    for col_a, col_b in zip(TRACE_COLUMNS[1:-1], TRACE_COLUMNS[2:], strict=True):  # time runs left to right
        assert (rows[:, c[col_a]] <= rows[:, c[col_b]]).all(), (col_a, col_b)


def test_after_tick_must_return_declared_publications():
    hub, node = launcher_configs()
    with Control("split_bad", hub) as ctl:
        runner = Runner(Split(bad_at=2), "split_bad", "lockstep", tick_hz=100, bus=node, duration_ticks=8)
        failure = []

        def run():
            try:
                runner.run()
            except ValueError as exc:
                failure.append(str(exc))

        th = threading.Thread(target=run)
        th.start()
        ctl.wait_for(["split"], 10)
        ctl.start(["split"], delay_s=0.0)
        th.join(10)
    assert failure and "after_tick returned 'plant/truth'" in failure[0] and runner.perf.ticks == 3
