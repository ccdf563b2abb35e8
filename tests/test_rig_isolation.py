"""Two runs at once on one machine (issue 4): two complete ``ops run`` process sets (ten processes, two
recorders, each set with its own hub as ``ops run`` makes it) with different run ids, lockstep, lab profile,
different seeds, at the same time on loopback.
Each log holds only its own run's keys, exactly its own message counts with unbroken sequence numbers, and
none of the other run's mocap frames (noisy, so unique to their seed)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
from rig_helpers import PER_TICK, ManualRig, expected_count, load

from bus.messages import TOPICS

pytestmark = pytest.mark.slow

DURATION_S = 5.0  # > 0.8 s of wall time even at 6x real time: longer than the second start takes
RIG = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")


def test_two_runs_at_once_do_not_see_each_other(tmp_path):
    """Both process sets are up (every token seen) before either run starts, and the two starts follow each
    other, so the runs overlap however long a busy host takes to start ten processes."""
    rigs = {}
    try:
        for seed in (1, 2):
            sc = load(
                "inspection_2020_short",
                scenario__duration_s=DURATION_S,
                scenario__seed=seed,
                plant__profile="lab",
                mocap__profile="lab",
            )
            rigs[seed] = ManualRig(sc, tmp_path / f"seed{seed}")
        for rig in rigs.values():
            rig.ctl.wait_for([s.name for s in rig.specs if s.alive_token], 120)
        rigs[1].start()  # tokens already there: settle, start, arm
        rigs[2].start()
        first_still_running = [n for n in RIG if rigs[1].procs[n].poll() is None]
        codes = {seed: rig.wait(RIG) for seed, rig in rigs.items()}
        logs = {seed: rig.finish() for seed, rig in rigs.items()}
    finally:
        for rig in rigs.values():
            rig.close()
    assert codes == {seed: dict.fromkeys(RIG, 0) for seed in rigs}, codes
    runs = {
        seed: SimpleNamespace(
            run_dir=rig.run_dir,
            log=logs[seed],
            resolved=json.loads((rig.run_dir / "scenario.json").read_text()),
        )
        for seed, rig in rigs.items()
    }
    a, b = runs[1], runs[2]
    id_a, id_b = a.run_dir.name, b.run_dir.name
    assert id_a != id_b
    # they did run at once: the first was still running when the second had started
    assert first_still_running == list(RIG), first_still_running
    for mine, other in ((a, b), (b, a)):
        log = mine.log
        assert log.run_ids == {mine.run_dir.name}
        assert all(m.topic == "/" + m.suffix for m in log.messages)  # no run id in the topic names
        assert log.suffixes() == set(TOPICS)
        for suffix in (*PER_TICK, "mocap/pose"):
            assert log.count(suffix) == expected_count(mine.resolved, suffix), (
                suffix,
                log.ticks(suffix)[:3],
                log.ticks(suffix)[-3:],
            )
            assert all(gaps == [] for gaps in log.seq_gaps(suffix).values()), suffix
        assert log.summary["gaps"] == 0
        assert all(s["reordered"] == 0 for s in log.summary["topics"].values())
        # the other run's mocap frames (other seed: other noise) appear nowhere in this log
        theirs = set(other.log.payloads("mocap/pose"))
        assert len(theirs) == other.log.count("mocap/pose")
        assert not theirs & {m.data for m in log.messages}
        # and the only start event is this run's own launcher's
        assert len(log.events("start")) == 1
