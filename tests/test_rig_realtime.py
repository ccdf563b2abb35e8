"""The rig end to end in real time (issue 4): the five processes of ``ops run`` for 10 s of wall time, each
on its own CLOCK_MONOTONIC timer from the common start instant (bus.RealTimeClock), the 2020 inspection case
(adaptive GSTA). The stamps are the wall clock, every tick of every node is either run or counted as skipped,
and the controller's deadline misses and input ages are in its telemetry and in the log (the runner's shutdown
counters on ops/events, recorded in the MCAP). The rates and miss percentages a host holds are timing bars:
benchmarks/bench_realtime.py measures them against a same-run baseline."""

from __future__ import annotations

import numpy as np
import pytest
from rig_helpers import PER_TICK, RATE_OF, launch, load

pytestmark = pytest.mark.slow

DURATION_S = 10.0
CONTROLLER_INPUTS = ("robot/sensors", "mocap/pose")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    sc = load("inspection_2020_short", scenario__duration_s=DURATION_S, scenario__mode="realtime")
    r = launch(sc, tmp_path_factory.mktemp("realtime"))
    assert r.outcome.ok, r.explain()
    return r


def test_every_topic_is_stamped_on_the_wall_clock_and_every_tick_is_run_or_counted(run):
    """The rate a busy host holds is benchmarks/bench_realtime.py's business; here: every per-tick topic's
    stamps are CLOCK_MONOTONIC, never before its tick's deadline from the common start, within the run, and
    increasing; the ticks are the publishers' own counters (a skipped tick leaves a hole, never a repeat); and
    each node's shutdown counters say every tick of the run was either run or skipped."""
    rates = run.resolved["rates"]
    start_ns = run.log.events("start")[0].start_ns
    assert len({rates[f] for f in RATE_OF.values()}) == 1  # one rate for every node of this scenario
    n_ticks = round(DURATION_S * rates["controller_hz"]) + 1  # ticks 0..N, t_N = the duration
    for suffix in (*PER_TICK, "mocap/pose"):
        msgs = run.log.decoded(suffix)
        assert len(msgs) > 0, suffix
        stamps = np.array([m.header.stamp_ns for m in msgs])
        assert stamps[0] >= start_ns and (stamps[-1] - start_ns) * 1e-9 < DURATION_S + 0.5, suffix
        assert np.all(np.diff(stamps) > 0), suffix
    for suffix in PER_TICK:
        ticks = np.array(run.log.ticks(suffix))
        assert np.all(np.diff(ticks) >= 1) and ticks[0] >= 0 and ticks[-1] < n_ticks, suffix
        # tick k of a node at rate r is due at start + k / r + its phase: never stamped before that
        period_ns = 1e9 / rates[RATE_OF[suffix]]
        stamps = np.array([m.header.stamp_ns for m in run.log.decoded(suffix)])
        assert np.all(stamps >= start_ns + ticks * period_ns - 1), suffix
    for node in ("plant_emulator", "mocap_bridge", "controller", "thruster_driver"):
        perf = run.log.perf(node)
        assert perf is not None, f"{node}'s shutdown counters are not in the log"
        assert perf["ticks"] + perf["ticks_skipped"] == n_ticks, (node, perf)
    # what the controller ran is what it published (and the recorder kept): one desired per tick run
    perf = run.log.perf("controller")
    assert run.log.count("controller/desired") == perf["ticks"], perf


def test_deadline_misses_and_input_ages_in_the_telemetry_and_the_log(run):
    tel = run.log.decoded("controller/telemetry")
    resolved_budget = run.resolved["controller"].get("budget_s")
    misses = np.array([m.deadline_misses for m in tel])
    assert np.all(np.diff(misses) >= 0)  # a running count
    assert all(m.budget_ns > 0 for m in tel)
    if resolved_budget is not None:
        assert all(m.budget_ns == round(resolved_budget * 1e9) for m in tel)
    assert np.median([m.compute_ns for m in tel]) > 0
    # every tick reports the age of both inputs once it has had them: wall-clock ages, never negative, and
    # measured (not a constant): how small they are is the benchmark's (benchmarks/bench_realtime.py)
    for suffix in CONTROLLER_INPUTS:
        ages = np.array([m.input_age_ns[suffix] for m in tel if suffix in m.input_age_ns])
        first = next(i for i, m in enumerate(tel) if suffix in m.input_age_ns)
        assert all(suffix in m.input_age_ns for m in tel[first:]), suffix  # once seen, always reported
        assert first < len(tel) // 2, (suffix, first)
        assert np.all(ages >= 0), suffix
        assert np.ptp(ages) > 0 and np.median(ages) < DURATION_S * 1e9, (suffix, np.median(ages))
    # the recorded log holds the same figures: the controller's runner counters at shutdown
    perf = run.log.perf("controller")
    assert perf is not None, "the controller's shutdown counters are not in the log"
    assert tel[-1].deadline_misses <= perf["deadline_misses"] <= tel[-1].deadline_misses + 1
    assert perf["ticks"] >= len(tel) and 0 <= perf["deadline_misses"] <= perf["ticks"], perf
