"""Two runs at once on one machine (issue 4): two complete ``ops run`` process sets (ten processes, two
recorders) with different run ids, lockstep, lab profile, different seeds, at the same time on loopback.
Each log holds only its own run's keys, exactly its own message counts with unbroken sequence numbers, and
none of the other run's mocap frames (noisy, so unique to their seed)."""

from __future__ import annotations

import threading

import pytest
from rig_helpers import PER_TICK, expected_count, launch, load

from bus.messages import TOPICS

pytestmark = pytest.mark.slow

DURATION_S = 2.0


def test_two_runs_at_once_do_not_see_each_other(tmp_path):
    runs: dict[int, object] = {}
    errors: list[BaseException] = []

    def go(seed: int) -> None:
        try:
            sc = load("inspection_2020_short", scenario__duration_s=DURATION_S, scenario__seed=seed,
                      plant__profile="lab", mocap__profile="lab")
            runs[seed] = launch(sc, tmp_path / f"seed{seed}")
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=go, args=(seed,)) for seed in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=180)
    assert not errors, errors
    a, b = runs[1], runs[2]
    assert a.outcome.ok, a.explain()
    assert b.outcome.ok, b.explain()
    id_a, id_b = a.run_dir.name, b.run_dir.name
    assert id_a != id_b
    # they did run at once: the recorders' receive times (CLOCK_MONOTONIC) overlap for most of the runs
    (a0, a1), (b0, b1) = ((min(m.publish_ns for m in r.log.messages),
                           max(m.publish_ns for m in r.log.messages)) for r in (a, b))
    assert min(a1, b1) - max(a0, b0) > 0.5 * min(a1 - a0, b1 - b0), ((a0, a1), (b0, b1))
    for mine, other in ((a, b), (b, a)):
        log = mine.log
        assert log.run_ids == {mine.run_dir.name}
        assert all(m.topic == "/" + m.suffix for m in log.messages)  # no run id in the topic names
        assert log.suffixes() == set(TOPICS)
        for suffix in (*PER_TICK, "mocap/pose"):
            assert log.count(suffix) == expected_count(mine.resolved, suffix), suffix
            assert all(gaps == [] for gaps in log.seq_gaps(suffix).values()), suffix
        assert log.summary["gaps"] == 0
        assert all(s["reordered"] == 0 for s in log.summary["topics"].values())
        # the other run's mocap frames (other seed: other noise) appear nowhere in this log
        theirs = set(other.log.payloads("mocap/pose"))
        assert len(theirs) == other.log.count("mocap/pose")
        assert not theirs & {m.data for m in log.messages}
        # and the only start event is this run's own launcher's
        assert len(log.events("start")) == 1
