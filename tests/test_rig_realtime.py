"""The rig end to end in real time (issue 4): the five processes of ``ops run`` for 10 s of wall time, each
on its own CLOCK_MONOTONIC timer from the common start instant (bus.RealTimeClock), the 2020 inspection case
(adaptive GSTA). Every topic's rate is within 2 % of nominal, the stamps are the wall clock, and the
controller's deadline misses and input ages are in its telemetry and in the log (the runner's shutdown
counters on ops/events, recorded in the MCAP)."""

from __future__ import annotations

import numpy as np
import pytest
from rig_helpers import PER_TICK, RATE_OF, launch, load

pytestmark = pytest.mark.slow

DURATION_S = 10.0
RATE_TOLERANCE = 0.02
CONTROLLER_INPUTS = ("robot/sensors", "mocap/pose")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    sc = load("inspection_2020_short", scenario__duration_s=DURATION_S, scenario__mode="realtime")
    r = launch(sc, tmp_path_factory.mktemp("realtime"))
    assert r.outcome.ok, r.explain()
    return r


def test_every_topic_within_2_percent_of_its_rate(run):
    rates = run.resolved["rates"]
    start_ns = run.log.events("start")[0].start_ns
    for suffix in (*PER_TICK, "mocap/pose"):
        nominal = rates[RATE_OF[suffix]]
        msgs = run.log.decoded(suffix)
        stamps = np.array([m.header.stamp_ns for m in msgs])
        # the count over the run (ticks 0..N at t_k = k / rate, N = duration * rate)
        by_count = (len(msgs) - 1) / DURATION_S
        assert abs(by_count / nominal - 1.0) <= RATE_TOLERANCE, (suffix, len(msgs), by_count)
        # the stamps are CLOCK_MONOTONIC from the common start and span the run
        span_s = (stamps[-1] - stamps[0]) * 1e-9
        assert abs((len(msgs) - 1) / span_s / nominal - 1.0) <= RATE_TOLERANCE, (suffix, span_s)
        assert stamps[0] >= start_ns and (stamps[-1] - start_ns) * 1e-9 < DURATION_S + 0.5
        assert np.all(np.diff(stamps) > 0)
    # the ticks are the publishers' own counters: increasing, a skipped tick leaves a hole, never a repeat
    for suffix in PER_TICK:
        assert np.all(np.diff(run.log.ticks(suffix)) >= 1), suffix


def test_deadline_misses_and_input_ages_in_the_telemetry_and_the_log(run):
    tel = run.log.decoded("controller/telemetry")
    resolved_budget = run.resolved["controller"].get("budget_s")
    misses = np.array([m.deadline_misses for m in tel])
    assert np.all(np.diff(misses) >= 0)  # a running count
    assert all(m.budget_ns > 0 for m in tel)
    if resolved_budget is not None:
        assert all(m.budget_ns == round(resolved_budget * 1e9) for m in tel)
    assert np.median([m.compute_ns for m in tel]) > 0
    # every tick reports the age of both inputs; in real time they are wall-clock ages, at most a few periods
    period_ns = 1e9 / run.resolved["rates"]["controller_hz"]
    for suffix in CONTROLLER_INPUTS:
        ages = np.array([m.input_age_ns[suffix] for m in tel if suffix in m.input_age_ns])
        assert len(ages) >= 0.98 * len(tel), suffix
        assert np.all(ages >= 0), suffix
        assert 0 < np.median(ages) < 3 * period_ns, (suffix, np.median(ages))
    # the recorded log holds the same figures: the controller's runner counters at shutdown
    perf = run.log.perf("controller")
    assert perf is not None, "the controller's shutdown counters are not in the log"
    assert tel[-1].deadline_misses <= perf["deadline_misses"] <= tel[-1].deadline_misses + 1
    assert perf["ticks"] >= len(tel)
    assert perf["deadline_misses"] <= 0.05 * perf["ticks"], perf  # a 10 ms tick on 2 shared cores
