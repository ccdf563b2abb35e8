"""Closed loop offline (controller.offline.run_offline): the 2020 robot, ideal profile, each law of the
inspection case with its thesis preset (Tables 6.1-6.4), holding the C-shape at a set-point for 60 s from a
10 cm / 5 deg offset, with the EKF as the velocity estimator (the 2020 rig's).

What the thesis does not print and these tests choose (docs: controller/offline.py, controller/ekf.py):
- the starting point of the adaptive gains (k1(0), alpha(0)): [10 e6, 5 e8]. With the presets' 0 the gains
  barely move: (3.28)/(6.51) freeze adaptation while |sigma| <= alpha_m = 0.05, and with K_p = 0.5 in (6.43)
  that is any position error below ~10 cm at rest, so the offset is never corrected within a minute;
- the EKF noise levels of noise-free sensors (the ideal profile): 0.5 mm, 0.2 mrad.
"""

import math

import numpy as np
import pytest

import vehicle
from controller.config import AllocationConfig, ControllerConfig
from controller.offline import run_offline
from controller.references import Schedule, shape_joints
from controller.so3 import exp3, matrix_to_quat
from plant_emulator import PlantConfig

C_SHAPE = shape_joints("c_shape", 8, math.radians(55.0))  # the 2020 inspection case's C-shape (Section 2.4.3)
POS_D = np.array([0.0, 0.0, -1.0])
IDEAL_EKF = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}
START = [10.0] * 6 + [5.0] * 8
CASES = {
    "gsta_adaptive": ("table_6_1", {"k1_0": START}),
    "sta_adaptive": ("table_6_2", {"alpha0": START}),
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


def _run(law, preset, gains, duration=60.0, q=C_SHAPE, **cfg):
    config = ControllerConfig.from_mapping(
        {"law": law, "preset": preset, "gains": gains, "ekf": IDEAL_EKF, **cfg}
    )
    schedule = Schedule.constant(POS_D, np.zeros(3), q)
    return run_offline(
        vehicle.eelume_2020(), PlantConfig.profile("ideal"), config, schedule, duration,
        control_hz=100, seed=0, initial=_initial(q),
    )  # fmt: skip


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
