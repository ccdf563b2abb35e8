"""The closed loop (the rig's nodes on the in-process transport, ops.inproc): the 2020 robot, ideal profile
(plant and mocap), each law of the inspection case with its thesis preset (Tables 6.1-6.4), holding the
C-shape at a set-point for 60 s from a 10 cm / 5 deg offset, with the EKF as the velocity estimator (the 2020
rig's).

What the thesis does not print and these tests take from our reconstruction (controller/presets.py,
docs/controllers.md): the starting point of the adaptive gains, k1(0) = alpha(0) = [20, 20, 20, 10, 20, 20,
3 e8] in the Table 6.1/6.2 presets (with the earlier [2 e6, e8], (6.51) freezes adaptation while
|sigma| <= alpha_m = 0.05, and the offset was corrected only slowly); the EKF noise levels of noise-free
sensors (the ideal profile): 0.5 mm, 0.2 mrad.
The default rig scenario (ops/scenarios/inspection_2020_short.toml: Table 6.1, EKF, set-point change and
the circle of joints 7-8) is run with its own settings past 30 s.
"""

import math

import numpy as np
import pytest

from controller.config import AllocationConfig
from controller.references import shape_joints
from controller.so3 import exp3, matrix_to_quat
from ops import inproc

C_SHAPE = shape_joints("c_shape", 8, math.radians(55.0))  # the 2020 inspection case's C-shape (Section 2.4.3)
POS_D = np.array([0.0, 0.0, -1.0])
IDEAL_EKF = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}
CASES = {
    "gsta_adaptive": ("table_6_1", {}),  # the presets' own starting gains
    "sta_adaptive": ("table_6_2", {}),
    "gsta": ("table_6_3", {}),
    "pid": ("table_6_4", {}),
}


def _initial(q):
    d = np.ones(3) / math.sqrt(3.0)
    return {
        "position": POS_D + 0.10 * d,
        "quaternion": matrix_to_quat(exp3(math.radians(5.0) * d)),
        "q": q,
    }


def hold(q, position=POS_D, **reference):
    """A [reference] holding `position`, level, joints `q` [rad] (through the filter at omega 0.2)."""
    return {
        "x_m": float(position[0]),
        "y_m": float(position[1]),
        "z_m": float(position[2]),
        "q_deg": np.degrees(q).tolist(),
        **reference,
    }


def _run(law, preset, gains, duration=60.0, q=C_SHAPE, **cfg):
    return inproc.run({
        "scenario": {"name": "closed_loop", "duration_s": duration, "seed": 0},
        "plant": {"profile": "ideal"}, "mocap": {"profile": "ideal"},
        "controller": {"law": law, "preset": preset, "gains": gains, "ekf": IDEAL_EKF, **cfg},
        "reference": hold(q)}, initial=_initial(q))  # fmt: skip


@pytest.mark.parametrize("law", list(CASES))
def test_holds_the_c_shape_from_an_offset(law):
    preset, gains = CASES[law]
    r = _run(law, preset, gains)
    assert r.position_error()[0] == pytest.approx(0.10, abs=1e-9)
    assert r.orientation_error_deg()[0] == pytest.approx(5.0, abs=1e-6)
    late = r.t >= 30.0
    assert r.position_error()[late].max() < 0.01
    assert r.orientation_error_deg()[late].max() < 1.0
    assert np.degrees(np.abs(r.joint_error()[late])).max() < 1.0
    # commands inside the actuators' ranges without clipping: +-60 N (+-100 driver command), +-16 Nm
    assert np.abs(r.command).max() < 100.0 and np.abs(r.thrust).max() < 60.0
    assert np.abs(r.joint_torque).max() < 16.0
    assert np.abs(r.wrench_error).max() < 1e-6  # T(q) f delivered every requested C-shape wrench
    # the estimator followed the truth (the sliding-mode laws' chattering shows as a few mrad/s)
    assert np.sqrt(np.mean((r.zeta_hat - r.zeta)[late] ** 2)) < 0.01
    if r.k1.size:  # adaptive gains: they rose, then stopped (bounded), as Section 6.1 claims
        assert np.all(r.k1[-1] >= r.k1[0]) and np.any(r.k1[-1] > r.k1[0])
        # over the last 15 s they grew by < 5 % (at the full rate omega1 sqrt(gamma1/2) the base gains
        # would have grown by 10.6, i.e. ~80 %)
        assert np.allclose(r.k1[-1], r.k1[int(0.75 * len(r.t))], rtol=0.05, atol=0)


def test_without_coupling_compensation_the_joints_are_pushed_off():
    """Why the allocation compensates B_q f: with (2.2) literally, the thrusts' 0.1-0.3 Nm/N on joints 3-6
    push the 45 deg C-shape (Section 2.3.3) of the Table 6.4 PID off by tens of degrees within 20 s; with the
    compensation the same run stays within 1.5 deg (measured: 1.3 deg)."""
    q45 = shape_joints("c_shape", 8, math.radians(45.0))
    r = _run("pid", "table_6_4", {}, duration=20.0, q=q45, allocation={"compensate_coupling": False})
    assert np.degrees(np.abs(r.joint_error()[r.t >= 8.0])).max() > 10.0
    assert AllocationConfig().compensate_coupling  # the default


def test_default_scenario_tracks_within_a_centimetre_and_a_degree():
    """ops/scenarios/inspection_2020_short.toml (the scenario itself on the in-process transport),
    extended to 45 s: from 30 s on < 1 cm and < 1 deg while joints 7-8 circle (measured: 0.19 cm, 0.64 deg);
    over the scenario's own 20 s RMSE < 0.5 cm / 0.5 deg (measured 0.14 cm, 0.14 deg; the rig measured
    1.4 cm RMSE, 4.5 cm max with the earlier starting gains). The adaptation does not run away on the
    moving head: the gains grow by < 5 % over the last 15 s."""
    from ops import scenario

    sc = scenario.load("inspection_2020_short").resolved()
    assert sc["controller"]["preset"] == "table_6_1" and sc["controller"]["observer"] == "ekf"
    r = inproc.run("inspection_2020_short", {"scenario.duration_s": 45.0})
    pe, oe = r.position_error(), r.orientation_error_deg()
    own, late = r.t < sc["scenario"]["duration_s"], r.t >= 30.0
    assert pe[late].max() < 0.01 and oe[late].max() < 1.0
    assert np.sqrt(np.mean(pe[own] ** 2)) < 0.005 and np.sqrt(np.mean(oe[own] ** 2)) < 0.5
    assert np.abs(r.thrust).max() < 60.0
    assert np.allclose(r.k1[-1], r.k1[r.t.searchsorted(30.0)], rtol=0.05, atol=0)
