"""The HOSMO (3.10)-(3.11) as the controller's observer (controller.core with observer = "hosmo"), closed
(the rig's nodes on the in-process transport, ops.inproc; ideal plant and mocap) around the plant of the
vehicle the presets belong to: the Eelume 2016, base link 1, position-mode
joints (their internal P-controller takes the reference angles, Section 2.3.1).

Trajectory: the first set-point change of Figure 2.5 (x, y, psi at once; sizes those of
ops/scenarios/c_shape_2016.toml: +1 m, +0.5 m, +20 deg) through the reference filter (omega 0.2), from rest
on the reference, 40 s. The thesis's figures for the HOSMO laws in simulation are Table 5.4 (C-shape):
position RMSE / maximum error 0.0059 / 0.0304 m for the GSTA (4.37), 0.0083 / 0.0497 m for the PID (5.4); and
its claim (Tables 5.2 vs 5.4, Section 5.2) that with the HOSMO the tracking is as good as with measured
velocities (PID: 0.0083 vs 0.0087 m, 0.0147 vs 0.0154 rad).
"""

import math

import numpy as np
import pytest

import vehicle
from bus.config import ConfigError
from controller.config import ControllerConfig
from controller.core import Controller, Measurements, SetPoint
from ops import inproc

STEP = {"times_s": [0.0, 1.0], "x_m": [0.0, 1.0], "y_m": [0.0, 0.5], "z_m": -1.0, "yaw_deg": [0.0, 20.0],
        "shape": "c_shape", "shape_angle_deg": 45.0, "omega_rad_s": 0.2}  # fmt: skip
DURATION = 40.0


def _run(law, preset, observer):
    return inproc.run(
        {
            "scenario": {"name": "hosmo_loop", "duration_s": DURATION, "seed": 0},
            "vehicle": {"model": "eelume_2016", "base_link": vehicle.eelume_2016().base_link},
            "plant": {"profile": "ideal"},
            "mocap": {"profile": "ideal"},
            "controller": {"law": law, "preset": preset, "observer": observer},
            "reference": STEP,
        }
    )


def _rmse(a):
    return float(np.sqrt(np.mean(np.asarray(a) ** 2)))


@pytest.fixture(scope="module")
def pid_runs():
    return _run("pid", "table_5_1_c_shape_hosmo", "hosmo"), _run("pid", "table_5_1_c_shape", "truth")


def test_pid_with_the_hosmo_tracks_as_with_true_velocities(pid_runs):
    """(5.4) with zeta_hat = J_e^-1 x2_hat (Table 5.1, L = 0.01) against (5.1) with the plant's velocities:
    the thesis finds the HOSMO version no worse (Tables 5.2/5.4); here within 2 % on both RMSEs."""
    hos, tru = pid_runs
    assert hos.position_error()[0] < 1e-9 and hos.position_error().max() > 0.02  # it had something to track
    assert _rmse(hos.position_error()) <= 1.02 * _rmse(tru.position_error())
    assert _rmse(hos.orientation_error_deg()) <= 1.02 * _rmse(tru.orientation_error_deg())
    # the observer's velocity (base and joints) against the plant's, after its 1 s of convergence
    late = hos.t >= 1.0
    assert np.sqrt(np.mean((hos.zeta_hat - hos.zeta)[late] ** 2)) < 1e-3
    # x_hat is the observer's x1_hat: within 1 mm / 1 mrad of the (noise-free) measured pose
    assert np.abs(hos.x_hat[late, :3] - hos.position[late]).max() < 1e-3
    # position-mode joints: the plant got the reference angles (the joints follow the C-shape)
    assert np.degrees(np.abs(hos.joint_error())).max() < 1.0


def test_gsta_with_the_hosmo_surface_and_input_4_37():
    """Table 4.1 C-shape w/HOSMO (surface (4.35), input (4.37), L = 0.1): the position stays inside the
    thesis's maximum error for this law, 0.0304 m (Table 5.4). The attitude is worse than the thesis's
    0.0205 rad (measured: 0.07-0.13 rad max): the base link's roll/pitch chatter on the compliant
    reconstructed joint servo (plant_emulator ServoParams kp = 40 Nm/rad), which (4.37)'s M J_e^-1 (...)
    with full M does not model (docs/controllers.md). The commands chatter between the thrust limits, so the
    maximum is sensitive to round-off: two arithmetics equal to 1e-12 (tests/test_speed_equivalence.py)
    part after the first set-point change and give 0.074 and 0.130 rad."""
    r = _run("gsta", "table_4_1_c_shape_hosmo", "hosmo")
    pe = r.position_error()
    assert pe.max() < 0.0304
    assert _rmse(pe) < 0.02
    assert math.radians(r.orientation_error_deg().max()) < 0.16
    assert np.degrees(np.abs(r.joint_error())).max() < 5.0


def test_the_hosmo_surface_needs_the_hosmo_observer():
    with pytest.raises(ConfigError) as exc:
        ControllerConfig.from_mapping({"law": "gsta", "preset": "table_4_1_c_shape_hosmo", "observer": "ekf"})
    assert exc.value.key == "controller.observer"
    with pytest.raises(ConfigError) as exc:
        ControllerConfig.from_mapping({"observer": "hosmo", "hosmo": {"L": -1.0}})
    assert exc.value.key == "controller.hosmo.L"


def test_hosmo_gain_comes_from_the_preset_or_the_section():
    sp = SetPoint([0, 0, -1.0], [0, 0, 0, 1.0], np.radians([45, 0, 45, 0, 45, 0, 45, 0]))
    desc = vehicle.eelume_2016()
    c = Controller(desc, ControllerConfig(law="gsta", preset="table_4_2_c_shape_hosmo", observer="hosmo"), sp)
    assert np.allclose(c.hosmo.L, 0.01)  # printed beside Table 4.2
    c = Controller(
        desc,
        ControllerConfig.from_mapping(
            {"law": "gsta", "preset": "table_4_2_c_shape_hosmo", "observer": "hosmo", "hosmo": {"L": 0.3}}
        ),
        sp,
    )
    assert np.allclose(c.hosmo.L, 0.3)
    c = Controller(vehicle.eelume_2020(), ControllerConfig(observer="hosmo"), sp)
    assert np.allclose(c.hosmo.L, 0.1)  # Table 6.1 prints no L: the default


def test_missing_measurements_are_predicted_through_and_latency_is_compensated():
    """A group that did not arrive is not corrected (y = x1_hat there); the mocap position exposed `age`
    before the tick is advanced by age * x2_hat."""
    q = np.radians([55, 0, 55, 0, 55, 0, 55, 0])
    ctrl = Controller(vehicle.eelume_2020(), ControllerConfig(observer="hosmo"), SetPoint([0, 0, -1.0],
                      [0, 0, 0, 1.0], q))  # fmt: skip
    x0 = np.r_[0.0, 0.0, -1.0, 0, 0, 0, 1.0, q]
    zeta0 = np.r_[0.1, 0.0, 0.0, np.zeros(11)]
    ctrl.reset(x0, zeta0)
    assert np.allclose(ctrl.hosmo.x2[:3], [0.1, 0, 0])
    x1 = ctrl.hosmo.x1.copy()
    ctrl.tick(0.0, 0.01, Measurements())  # nothing arrived: x1_hat_dot = x2_hat (z1 = 0)
    assert ctrl.hosmo.x1[0] == pytest.approx(x1[0] + 0.01 * 0.1, abs=1e-15)
    # a 50 ms-old frame showing where the robot was 50 ms before at the estimated speed: no correction
    xnow, v = ctrl.hosmo.x1[0], ctrl.hosmo.x2[0]
    meas = Measurements(np.array([0, 0, 0, 1.0]), ctrl.hosmo.x1[6:].copy(), np.array([xnow - 0.05 * v, 0.0,
                        -1.0]), position_age_s=0.05)  # fmt: skip
    out = ctrl.tick(0.01, 0.01, meas)
    assert ctrl.hosmo.x1[0] == pytest.approx(xnow + 0.01 * v, abs=1e-12) and np.all(np.isfinite(out.thrust))
    with pytest.raises(ValueError, match="quaternion"):
        ctrl.tick(0.02, 0.01, Measurements(np.array([0, 0, 0, 2.0]), q, None))
