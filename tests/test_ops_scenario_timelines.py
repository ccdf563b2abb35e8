"""The shipped cases' timelines against what the thesis text says about them (Sections 2.3.3, 2.4.3, 6.3.1,
6.4, 7.4.2, 7.5.1): set-point times, which coordinates change when, the values it gives, and the run lengths
its discussion implies. The quotes are checked in the thesis text itself; the figures' time axes are not in
it."""

from __future__ import annotations

import pytest

from ops import scenario

COORDS = ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg")
SHORT = {"x_m": "x", "y_m": "y", "z_m": "z", "roll_deg": "phi", "pitch_deg": "theta", "yaw_deg": "psi"}


def _ref(name):
    sc = scenario.load(name).resolved()
    return sc, sc["reference"]


def _series(ref, key):
    times = ref.get("times_s", [0.0])
    v = ref.get(key, 0.0)
    return list(v) if isinstance(v, list) else [v] * len(times)


def changes(ref) -> dict[float, set[str]]:
    """{time: the coordinates whose set-point changes then} (thesis symbols x, y, z, phi, theta, psi)."""
    times = ref["times_s"]
    out = {}
    for i in range(1, len(times)):
        moved = {SHORT[k] for k in COORDS if _series(ref, k)[i] != _series(ref, k)[i - 1]}
        out[float(times[i])] = moved
    return out


def _has(thesis, *quotes):
    text = " ".join(thesis.read_text(encoding="utf-8").split())
    for q in quotes:
        assert q in text, q


@pytest.mark.parametrize(
    "name,z",
    [
        ("c_shape_2016", (-1.0, -0.7)),
        ("c_shape_moving_head_2016", (-0.7, -0.5)),
        ("i_shape_2016", (-0.7, -0.5)),
    ],
)
def test_figure_2_5_timeline(thesis, name, z):
    _has(
        thesis,
        "At 100 s, we change the reference for x , y and ψ , and at 300 s, we change the reference "
        "for z and θ . We also change the reference for x , ψ and θ at 450 s and for x , y and z at "
        "600 s.",
        "For the C-shape, the reference for z starts at -1 and goes to -0.7 , and for the C-shape with a "
        "moving head and the I-shape, the z reference starts at -0.7 and goes to -0.5 .",
    )
    sc, ref = _ref(name)
    assert changes(ref) == {
        100.0: {"x", "y", "psi"},
        300.0: {"z", "theta"},
        450.0: {"x", "psi", "theta"},
        600.0: {"x", "y", "z"},
    }
    assert set(_series(ref, "z_m")) == set(z) and _series(ref, "z_m")[0] == z[0]  # only the two values given
    assert max(_series(ref, "pitch_deg")) == 10.0
    assert sc["scenario"]["duration_s"] > 600.0  # "a small deviation in psi at 600 s" is in the runs


@pytest.mark.parametrize("name", ["inspection_2020", "inspection_2020_lab"])
def test_inspection_2020_timeline(thesis, name):
    _has(
        thesis,
        "We do see some chattering in the beginning of the simulation, however, this stops after "
        "approximately 300 s.",
        "some small oscillations on joints q_3 and q_5 after approximately 200 s. These oscillations may "
        "occur because of the position and orientation movement of the AIAUV.",
        "except for yaw, where there are some small oscillations around 200 s.",
    )
    sc, ref = _ref(name)
    assert sc["scenario"]["duration_s"] > 300.0
    moves = changes(ref)
    near_200 = [t for t in moves if 180.0 <= t <= 200.0]
    assert near_200 and {"x", "psi"} <= moves[near_200[0]]  # a position and orientation move before ~200 s
    assert ref["pattern"] == "circle" and ref["shape_angle_deg"] == 55.0
    assert ref["pattern_start_s"] < near_200[0]  # "after some time": the circle runs through the move


def test_task_priority_2020_timeline(thesis):
    _has(
        thesis,
        "small transient deviations at approximately 200 s and 400 s in the position and in the yaw "
        "orientation. These transient errors correspond to a roll movement of the front end",
        "small transient errors in the roll and pitch directions at approximately 550 s, which correspond "
        "to movement in the x -direction for task 1.",
    )
    sc, ref = _ref("task_priority_2020")
    assert changes(ref) == {200.0: {"phi"}, 400.0: {"phi"}, 550.0: {"x"}}
    assert sc["scenario"]["duration_s"] >= 600.0
    assert sc["controller"]["tasks"] == "front_back_pose"


@pytest.mark.parametrize("name", ["task_priority_2016", "task_priority_2016_short_links"])
def test_task_priority_2016_changes_the_centre_link_pitch_and_yaw(thesis, name):
    _has(
        thesis,
        "some transient deviations can be observed for the front and the back orientations when "
        "changing the pitch and yaw set-points for the centre link.",
    )
    sc, ref = _ref(name)
    moved = set().union(*changes(ref).values())
    assert {"theta", "psi"} <= moved
    assert sc["controller"]["tasks"] == "centre_pitch_yaw"
    assert sc["scenario"]["duration_s"] > max(ref["times_s"]) + 30.0  # the last transient settles in the run
