"""controller.offline / controller.core: the loop's plumbing, checked against the plant and the vehicle."""

import math

import numpy as np
import pytest

import vehicle
from controller.config import ControllerConfig
from controller.core import Controller, Measurements, SetPoint
from controller.offline import MeasurementNoise, run_offline
from controller.references import Schedule, shape_joints
from plant_emulator import PlantConfig

Q55 = shape_joints("c_shape", 8, math.radians(55.0))
IDEAL_EKF = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}


def _cfg(**kw):
    return ControllerConfig.from_mapping({"law": "gsta", "preset": "table_6_3", "ekf": IDEAL_EKF, **kw})


def test_tick_kinematics_match_the_vehicle_functions():
    desc = vehicle.eelume_2020()
    ctrl = Controller(desc, _cfg(reference="srmtp"), SetPoint([0, 0, -1.0], [0, 0, 0, 1.0], Q55))
    rng = np.random.default_rng(0)
    quat = np.array([0.1, 0.05, -0.02, 0.99])
    x = vehicle.configuration((0.1, -0.2, -1.0), quat / np.linalg.norm(quat), Q55 + rng.normal(0, 0.2, 8))
    ctrl._kinematics(x)
    m, d = ctrl.model, vehicle.Data(ctrl.model)
    assert np.allclose(ctrl._B, vehicle.thruster_jacobian(m, d, x), atol=1e-12)
    (pf, Rf), (pb, Rb), Jf, Jb = ctrl._end_poses()
    (pf2, Rf2), (pb2, Rb2) = vehicle.end_poses(m, d, x)
    assert np.allclose(pf, pf2) and np.allclose(pb, pb2) and np.allclose(Rf, Rf2) and np.allclose(Rb, Rb2)
    assert np.allclose(Jf, vehicle.front_end_jacobian(m, d, x), atol=1e-12)
    assert np.allclose(Jb, vehicle.back_end_jacobian(m, d, x), atol=1e-12)


def test_driver_map_and_ideal_thrusters_and_determinism():
    sched = Schedule.constant([0, 0, -1.0], np.zeros(3), Q55)
    init = {"position": [0.05, 0.0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55}
    noise = MeasurementNoise(position_std_m=5e-4, orientation_std_rad=2e-4, joint_std_rad=2e-4)
    runs = [
        run_offline(vehicle.eelume_2020(), PlantConfig.profile("ideal"), _cfg(), sched, 2.0, seed=s,
                    initial=init, noise=noise)
        for s in (1, 1, 2)
    ]  # fmt: skip
    r = runs[0]
    assert r.t.shape == (200,) and r.thrust.shape == (200, 12) and r.tau.shape == (200, 14)
    assert np.allclose(r.command, np.clip(100.0 * r.thrust / 60.0, -100, 100))
    # ideal profile: instantaneous linear thrusters, so the plant delivers the previous tick's desired thrust
    assert np.allclose(r.actual_thrust[1:], r.thrust[:-1], atol=1e-9)
    assert np.array_equal(runs[0].tau, runs[1].tau)  # same seed: the same run
    assert not np.array_equal(runs[0].tau, runs[2].tau)  # another seed: other noise
    assert r.position_error()[-1] < r.position_error()[0]


def test_srmtp_mode_reduces_the_front_and_back_task_errors():
    """(2.13) on the plant: front- and back-end poses of a shifted, turned C-shape, Table 7.4's GSTA."""
    sched = Schedule.constant([0.1, 0.05, -0.95], np.radians([0, 0, 5.0]), Q55)
    r = run_offline(vehicle.eelume_2020(), PlantConfig.profile("ideal"),
                    _cfg(preset="table_7_4", reference="srmtp"), sched, 20.0,
                    initial={"position": [0, 0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55})  # fmt: skip
    e = np.array([[np.linalg.norm(te) for te in tes] for tes in r.task_error])
    assert e.shape == (2000, 2) and e[0, 0] > 0.15 and e[0, 1] > 0.1
    assert e[-500:, 0].max() < 0.3 * e[0, 0] and e[-500:, 1].max() < 0.3 * e[0, 1]
    assert np.abs(r.thrust).max() < 60.0  # (the joint torques do reach the 16 Nm limit here: chattering)


def test_bad_use_raises():
    desc = vehicle.eelume_2020()
    ctrl = Controller(desc, _cfg(observer="truth"), SetPoint([0, 0, -1.0], [0, 0, 0, 1.0], Q55))
    with pytest.raises(ValueError, match="truth"):
        ctrl.tick(0.0, 0.01, Measurements())
    with pytest.raises(ValueError, match="reference"):
        Controller(desc, _cfg(), object())
    with pytest.raises(ValueError, match="centre link"):
        Controller(desc.with_base(1), _cfg(reference="srmtp", tasks="centre_pitch_yaw"), Schedule.constant(
            [0, 0, -1.0], np.zeros(3), Q55))
    hold = Schedule.constant([0, 0, -1.0], np.zeros(3), Q55)
    with pytest.raises(ValueError, match="duration"):
        run_offline(desc, PlantConfig.profile("ideal"), _cfg(), hold, 0.0)


def test_prepare_ahead_of_the_tick_is_the_same_run():
    """Controller.prepare (the node's after_tick: EKF time update and reference ahead) changes nothing: the
    run with it is bit-identical to the run without, with a moving reference and measurement noise."""
    sched = Schedule.from_mapping({"times_s": [0.0, 0.5], "x_m": [0.0, 0.05], "z_m": -1.0,
                                   "yaw_deg": [0.0, 3.0], "shape_angle_deg": 55.0})
    init = {"position": [0.0, 0.0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55}
    noise = MeasurementNoise(position_std_m=5e-4, orientation_std_rad=2e-4, joint_std_rad=2e-4)
    cfg = ControllerConfig.from_mapping({"law": "gsta_adaptive", "preset": "table_6_1", "ekf": IDEAL_EKF})
    a, b = (run_offline(vehicle.eelume_2020(), PlantConfig.profile("ideal"), cfg, sched, 1.5, seed=3,
                        initial=init, noise=noise, prepare=p) for p in (False, True))
    for name in ("position", "x_hat", "zeta_hat", "tau", "thrust", "position_d", "k1"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.abs(a.position_d[-1] - a.position_d[0]).max() > 1e-5  # the (filtered) reference did move


def test_command_delay_applies_each_command_d_ticks_later():
    """command_delay_ticks = d: the step out of t_k takes the command of tick k-d (ideal thrusters: the plant
    delivers the desired thrust of tick k-1-d at t_k), none before; d = 0 is the undelayed run, bit for
    bit."""
    sched = Schedule.constant([0, 0, -1.0], np.zeros(3), Q55)
    init = {"position": [0.05, 0.0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55}
    args = (vehicle.eelume_2020(), PlantConfig.profile("ideal"), _cfg(), sched, 1.0)
    r0, r0b, r2 = (run_offline(*args, initial=init, **kw)
                   for kw in ({}, {"command_delay_ticks": 0}, {"command_delay_ticks": 2}))
    assert np.array_equal(r0.tau, r0b.tau) and np.array_equal(r0.position, r0b.position)
    np.testing.assert_array_equal(r2.actual_thrust[:3], 0.0)
    assert np.abs(r2.thrust[:-3]).max() > 1.0
    np.testing.assert_allclose(r2.actual_thrust[3:], r2.thrust[:-3], atol=1e-9)
    assert not np.allclose(r2.position, r0.position, atol=1e-6)  # the delay changes the run
    with pytest.raises(ValueError, match="command_delay_ticks"):
        run_offline(*args, command_delay_ticks=-1)


def test_tick_times_are_the_rigs_at_300_hz():
    """The offline loop's ticks are at k * bus.clock.period_s(hz), whole nanoseconds, as the rig's clocks:
    at 300 Hz that is not k / 300."""
    from bus.clock import period_s

    sched = Schedule.constant([0, 0, -1.0], np.zeros(3), Q55)
    r = run_offline(vehicle.eelume_2020(), PlantConfig.profile("ideal"), _cfg(), sched, 0.05,
                    control_hz=300.0)
    assert len(r.t) == 15
    assert np.array_equal(r.t, np.arange(15) * period_s(300.0)) and r.t[3] != 3 / 300.0


def test_prepare_then_a_longer_tick_predicts_the_remainder():
    """A tick after a skipped one (dt = 2 periods) after prepare(dt = 1 period): the EKF predicts the rest,
    so the filter time advances by 2 periods either way; a shorter dt than prepared is refused."""
    desc = vehicle.eelume_2020()
    x0 = np.r_[0.0, 0.0, -1.0, 0, 0, 0, 1.0, Q55]
    meas = Measurements(quaternion=x0[3:7], q=x0[7:], position=x0[:3])
    c1, c2 = (Controller(desc, _cfg(), Schedule.constant([0, 0, -1.0], np.zeros(3), Q55)) for _ in range(2))
    for c in (c1, c2):
        c.reset(x0, None, 0.0)
        c.tick(0.01, 0.01, meas)
    c2.prepare(0.02, 0.01)
    o1, o2 = c1.tick(0.03, 0.02, meas), c2.tick(0.03, 0.02, meas)
    assert np.allclose(o1.x_hat, o2.x_hat, atol=1e-12) and np.allclose(o1.tau, o2.tau, atol=1e-9)
    c2.prepare(0.04, 0.01)
    with pytest.raises(ValueError, match="shorter than the prepared"):
        c2.tick(0.035, 0.005, meas)
