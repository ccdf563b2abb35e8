"""bus.process: the shared `python -m` entry point's helpers (rate division, fault windows, the scenario)."""

import json

import pytest

from bus.process import every, in_window, load_scenario


def test_every_divides_or_names_the_rate():
    assert every(100.0, 100.0, "sensors_hz") == 1 and every(100.0, 20.0, "mocap_hz") == 5
    with pytest.raises(ValueError, match="rates.truth_hz"):
        every(100.0, 30.0, "truth_hz")
    with pytest.raises(ValueError, match="rates.mocap_hz"):
        every(100.0, 200.0, "mocap_hz")


def test_fault_window_is_half_open_on_tick_times():
    ticks = [k * 0.01 for k in range(40)]
    inside = [k for k, t in enumerate(ticks) if in_window(t, 0.05, 0.1)]
    assert inside == list(range(5, 15))  # 0.1 s = 10 ticks, although 0.05 + 0.1 > 0.15 in floating point
    assert [k for k, t in enumerate(ticks) if in_window(t, 0.07, 0.0)] == list(range(7, 40))  # 0: to the end
    assert not any(in_window(t, 1.0, 0.5) for t in ticks)


def test_load_scenario_names_the_file(tmp_path):
    good = tmp_path / "s.json"
    good.write_text(json.dumps({"scenario": {"mode": "lockstep"}}))
    assert load_scenario(good, "plant_emulator")["scenario"]["mode"] == "lockstep"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for path in (bad, tmp_path / "missing.json"):
        with pytest.raises(SystemExit, match=path.name):
            load_scenario(path, "controller")
