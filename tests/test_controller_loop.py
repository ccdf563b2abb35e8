"""controller.core in the closed loop (the rig's nodes on the in-process transport, ops.inproc): the loop's
plumbing, checked against the plant, the vehicle and the driver's map.

The measurement noise of these runs is the rig's own: the plant node's sensor noise (orientation q (x)
Exp(dtheta), joint angles; ``plant.sensor_noise_*``) and the mocap model's (``mocap.noise_*``), seeded from
``scenario.seed`` (there is no separate noise model of the loop)."""

import math

import numpy as np
import pytest

import vehicle
from bus.config import ConfigError
from controller.config import ControllerConfig
from controller.core import Controller, Measurements, SetPoint
from controller.references import Schedule, shape_joints
from ops import inproc

Q55 = shape_joints("c_shape", 8, math.radians(55.0))
IDEAL_EKF = {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}
NOISE = {
    "plant": {
        "profile": "ideal",
        "sensor_noise_orientation_deg": math.degrees(2e-4),
        "sensor_noise_joint_deg": math.degrees(2e-4),
    },
    "mocap": {"profile": "ideal", "noise_position_m": 5e-4},
}
"""The EKF's noise levels as the sensors' (0.5 mm, 0.2 mrad), on the ideal plant and mocap."""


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


def scenario(duration, reference=None, seed=0, **sections):
    """A scenario mapping: the ideal plant and mocap, the Table 6.3 GSTA with the EKF, the C-shape held."""
    ref = reference or {"x_m": 0.0, "y_m": 0.0, "z_m": -1.0, "q_deg": np.degrees(Q55).tolist()}
    out = {
        "scenario": {"name": "loop", "duration_s": duration, "seed": seed},
        "plant": {"profile": "ideal"},
        "mocap": {"profile": "ideal"},
        "controller": {"law": "gsta", "preset": "table_6_3", "ekf": IDEAL_EKF},
        "reference": ref,
    }
    for name, section in sections.items():
        out[name] = {**out.get(name, {}), **section}
    return out


OFFSET = {"position": [0.05, 0.0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55}


def test_driver_map_and_ideal_thrusters_and_determinism():
    runs = [inproc.run(scenario(2.0, seed=s, **NOISE), initial=OFFSET) for s in (1, 1, 2)]
    r = runs[0]
    assert r.t.shape == (201,) and r.thrust.shape == (201, 12) and r.tau.shape == (201, 14)
    assert np.allclose(r.command, np.clip(100.0 * r.thrust / 60.0, -100, 100))
    # ideal profile: instantaneous linear thrusters, so the plant delivers the previous tick's desired thrust
    assert np.allclose(r.actual_thrust[1:], r.thrust[:-1], atol=1e-9)
    assert np.array_equal(runs[0].tau, runs[1].tau)  # same seed: the same run
    assert not np.array_equal(runs[0].tau, runs[2].tau)  # another seed: other noise
    assert r.position_error()[-1] < r.position_error()[0]


def test_srmtp_mode_reduces_the_front_and_back_task_errors():
    """(2.13) on the plant: front- and back-end poses of a shifted, turned C-shape, Table 7.4's GSTA."""
    ref = {"x_m": 0.1, "y_m": 0.05, "z_m": -0.95, "yaw_deg": 5.0, "q_deg": np.degrees(Q55).tolist()}
    r = inproc.run(
        scenario(20.0, ref, controller={"preset": "table_7_4", "reference": "srmtp"}),
        initial={"position": [0, 0, -1.0], "quaternion": [0, 0, 0, 1.0], "q": Q55},
    )
    e = np.array([[np.linalg.norm(te) for te in tes] for tes in r.task_error])
    assert e.shape == (2001, 2) and e[0, 0] > 0.15 and e[0, 1] > 0.1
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
        Controller(
            desc.with_base(1),
            _cfg(reference="srmtp", tasks="centre_pitch_yaw"),
            Schedule.constant([0, 0, -1.0], np.zeros(3), Q55),
        )
    with pytest.raises(ConfigError) as exc:
        inproc.run(scenario(0.0))
    assert exc.value.key == "scenario.duration_s"


def test_prepare_ahead_of_the_tick_is_the_same_run():
    """Controller.prepare (the node's after_tick: EKF time update and reference ahead) changes nothing: the
    node's recorded estimate and law output, with a moving reference, the lab mocap (latency, noise,
    dropouts) and sensor noise, are bit-identical to a fresh Controller fed the same recorded measurements
    tick by tick without prepare."""
    from bus.clock import period_s

    ref = {
        "times_s": [0.0, 0.5],
        "x_m": [0.0, 0.05],
        "z_m": -1.0,
        "yaw_deg": [0.0, 3.0],
        "shape_angle_deg": 55.0,
    }
    sc = scenario(
        1.5,
        ref,
        seed=3,
        plant=NOISE["plant"],
        mocap={"profile": "lab"},
        controller={"law": "gsta_adaptive", "preset": "table_6_1"},
    )
    r = inproc.run(sc)
    sensors, poses = r.messages["robot/sensors"], r.messages["mocap/pose"]
    assert len(sensors) == len(poses) == 151
    ctrl = Controller(
        vehicle.eelume_2020(), ControllerConfig.from_mapping(sc["controller"]), Schedule.from_mapping(ref)
    )
    dt = period_s(100.0)
    tau, x_hat = [], []
    for k, (s, p) in enumerate(zip(sensors, poses, strict=True)):
        t = k * dt
        if k == 0:
            assert p.valid
            ctrl.reset(np.concatenate([p.position, s.quaternion, s.q]), None, t)
        meas = Measurements(
            quaternion=np.asarray(s.quaternion),
            q=np.asarray(s.q),
            position=np.asarray(p.position) if p.valid else None,
            position_age_s=max(0.0, (round(t * 1e9) - p.sample_ns) * 1e-9) if p.valid else 0.0,
        )
        out = ctrl.tick(t, dt, meas)
        tau.append(out.tau)
        x_hat.append(out.x_hat)
    assert np.array_equal(np.array(tau), r.tau) and np.array_equal(np.array(x_hat), r.x_hat)
    assert np.abs(r.position_d[-1] - r.position_d[0]).max() > 1e-5  # the (filtered) reference did move
    assert np.std(np.array([p.position for p in poses if p.valid])[:, 1]) > 1e-4  # and the mocap was noisy


def test_command_delay_applies_each_command_d_ticks_later():
    """scenario.command_delay_ticks = d: the step out of t_k takes the command of tick k-d (ideal thrusters:
    the plant delivers the desired thrust of tick k-1-d at t_k), none before."""
    r0, r2 = (inproc.run(scenario(1.0, scenario={"command_delay_ticks": d}), initial=OFFSET) for d in (0, 2))
    np.testing.assert_array_equal(r2.actual_thrust[:3], 0.0)
    assert np.abs(r2.thrust[:-3]).max() > 1.0
    np.testing.assert_allclose(r2.actual_thrust[3:], r2.thrust[:-3], atol=1e-9)
    np.testing.assert_allclose(r0.actual_thrust[1:], r0.thrust[:-1], atol=1e-9)
    assert not np.allclose(r2.position, r0.position, atol=1e-6)  # the delay changes the run
    with pytest.raises(ConfigError) as exc:
        inproc.run(scenario(1.0, scenario={"command_delay_ticks": -1}))
    assert exc.value.key == "scenario.command_delay_ticks"


def test_tick_times_are_the_rigs_at_300_hz():
    """The loop's ticks are at k * bus.clock.period_s(hz), whole nanoseconds: at 300 Hz not k / 300."""
    from bus.clock import period_s

    rates = {f"{k}_hz": 300.0 for k in ("controller", "sensors", "truth", "mocap")}
    r = inproc.run(scenario(0.05, rates=rates))
    assert len(r.t) == 16 and len(r.tau) == 16
    assert np.array_equal(r.t, np.arange(16) * period_s(300.0)) and r.t[3] != 3 / 300.0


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
