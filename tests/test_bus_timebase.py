"""The time base of a real-time run across hosts (bus.clock.base_ns, estimate_offset, check_offsets;
bus.lifecycle.Control.probe; the launcher's check at start): an NTP-style estimate against clocks with an
injected offset (RealTimeClock takes its time source), a real node process whose clock is off
(AIAUV_TIME_OFFSET_NS) measured over Zenoh, and `ops run` refusing to start a real-time run whose nodes'
clocks are beyond ``bus.clock_offset_bound_s``, naming them."""

import json
import os
import subprocess
import sys
import time
import uuid

import pytest

from bus.clock import TIME_OFFSET_ENV, RealTimeClock, base_ns, check_offsets, estimate_offset


class FakeTime:
    """A host's clock: a shared true time plus the host's own offset."""

    def __init__(self, true: list[int], offset_ns: int):
        self.true, self.offset_ns = true, offset_ns

    def __call__(self) -> int:
        return self.true[0] + self.offset_ns


@pytest.mark.parametrize("offset_ns", [0, 3_000_000, -42_000_000])
@pytest.mark.parametrize("legs_ns", [(200_000, 200_000), (50_000, 450_000)])
def test_the_estimate_finds_an_injected_offset_within_half_the_round_trip(offset_ns, legs_ns):
    true = [1_000_000_000]
    local = RealTimeClock(0.01, monotonic_ns=FakeTime(true, 0), sleep=lambda s: None)
    remote = RealTimeClock(0.01, monotonic_ns=FakeTime(true, offset_ns), sleep=lambda s: None)
    t0 = local.now_ns()
    true[0] += legs_ns[0]
    t1 = remote.now_ns()
    true[0] += legs_ns[1]
    t2 = local.now_ns()
    offset, rtt = estimate_offset(t0, t1, t2)
    assert rtt == sum(legs_ns)
    assert abs(offset - offset_ns) <= rtt // 2
    if legs_ns[0] == legs_ns[1]:
        assert offset == offset_ns  # symmetric legs: exact


def test_the_bound_check_names_the_nodes_beyond_it():
    ok = {"plant_emulator": (100_000, 300_000), "controller": (-400_000, 100_000)}
    assert check_offsets(ok, 0.001) == ""
    bad = {**ok, "controller": (-2_500_000, 200_000)}
    reason = check_offsets(bad, 0.001)
    assert "controller -2.500 ms (round trip 0.200 ms)" in reason and "plant_emulator" not in reason
    assert "chrony or PTP" in reason
    # an offset within the bound once its uncertainty (half the round trip) is allowed for passes
    assert check_offsets({"x": (1_400_000, 1_000_000)}, 0.001) == ""
    with pytest.raises(ValueError, match="before it was sent"):
        estimate_offset(10, 5, 9)


@pytest.mark.slow
def test_a_node_whose_clock_is_off_is_measured_over_zenoh(tmp_path):
    from bus.lifecycle import Control
    from bus.session import env_for, launcher_configs

    path = tmp_path / "scenario.json"
    path.write_text(
        json.dumps(
            {
                "scenario": {"name": "t", "mode": "realtime", "duration_s": 30.0, "seed": 1},
                "vehicle": {"model": "eelume_2020", "base_link": 5},
                "rates": {"controller_hz": 100.0},
            }
        )
    )
    run_id = f"tb-{uuid.uuid4().hex[:8]}"
    injected = 7_000_000
    hub, node = launcher_configs()
    env = {**os.environ, **env_for(node), TIME_OFFSET_ENV: str(injected)}
    with Control(run_id, hub) as ctl:
        proc = subprocess.Popen(
            [sys.executable, "-m", "thruster_driver", "--scenario", str(path), "--run-id", run_id],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
        )
        try:
            ctl.wait_for(["thruster_driver"], 30)
            t = base_ns()
            offsets = ctl.probe(["thruster_driver"])
            assert base_ns() - t < 5e9
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    offset, rtt = offsets["thruster_driver"]
    assert 0 < rtt < 50_000_000
    assert abs(offset - injected) <= rtt // 2 + 100_000
    assert "thruster_driver +7" in check_offsets(offsets, 0.001)


@pytest.mark.slow
def test_ops_run_refuses_a_real_time_run_whose_clocks_are_off(tmp_path, monkeypatch):
    from rig_helpers import launch, load

    monkeypatch.setenv(TIME_OFFSET_ENV, "25000000")  # every node 25 ms ahead of the launcher (this process)
    t0 = time.monotonic()
    run = launch(load("inspection_2020_short", scenario__mode="realtime", scenario__duration_s=5.0), tmp_path)
    assert not run.outcome.ok
    assert "clock offset beyond bus.clock_offset_bound_s = 1 ms" in run.outcome.reason, run.explain()
    assert run.outcome.failed_node in ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")
    assert run.outcome.ticks == 0 and time.monotonic() - t0 < 120
    info = [e.text for e in run.log.events("info") if e.text.startswith("clock offsets")]
    assert info, "the measured offsets are an event in the log"
    offsets = json.loads(info[0].split(": ", 1)[1])
    assert set(offsets) >= {"plant_emulator", "mocap_bridge", "controller", "thruster_driver"}
    assert all(abs(o - 25_000_000) <= r // 2 + 200_000 for o, r in offsets.values())
    assert not run.log.by_suffix.get("driver/command")  # nothing ran
