"""controller.node: on_tick wiring with real bus messages and the real plant (the Zenoh runner itself is
exercised by the ops launcher tests); messages round-trip through the bus codec."""

import math

import numpy as np

import vehicle
from bus.codec import decode, encode
from bus.messages import ControllerTelemetry, Desired, MocapPose, RobotSensors
from bus.node import Inputs, Perf, Received, tick_outputs
from controller.node import ControllerNode, build
from plant_emulator import Plant, PlantConfig

SCENARIO = {
    "scenario": {"mode": "lockstep", "duration_s": 5.0},
    "vehicle": {"model": "eelume_2020", "base_link": 5},
    "rates": {"controller_hz": 100.0, "sensors_hz": 100.0, "mocap_hz": 100.0},
    "controller": {"law": "gsta", "preset": "table_6_3", "observer": "ekf",
                   "ekf": {"position_std_m": 5e-4, "orientation_std_rad": 2e-4, "joint_std_rad": 2e-4}},
    "reference": {"x_m": 0.0, "y_m": 0.0, "z_m": -1.0, "shape": "c_shape", "shape_angle_deg": 55.0},
}  # fmt: skip


def _inputs(tick, msgs, perf):
    latest = {k: Received(m, 0) for k, m in msgs.items()}
    return Inputs(latest, {k: [r] for k, r in latest.items()}, perf, tick)


def _messages(plant, tick, valid=True):
    s = plant.state
    ns = round(tick * 0.01 * 1e9)
    sensors = RobotSensors(tick=tick, sample_ns=ns, quaternion=list(s.quaternion), q=list(s.q))
    mocap = MocapPose(tick=tick, frame=tick, sample_ns=ns - 10_000_000, valid=valid,
                      position=list(s.position), quaternion=list(s.quaternion),
                      reason="" if valid else "dropout")  # fmt: skip
    return {"robot/sensors": sensors, "mocap/pose": mocap}


def test_node_closes_the_loop_on_the_plant():
    node, kwargs = build(SCENARIO)
    assert isinstance(node, ControllerNode) and kwargs["duration_ticks"] == 501
    assert node.gates == [("robot/sensors", 0, 1), ("mocap/pose", 0, 1)]
    assert "plant/truth" not in node.subscriptions
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("ideal"))
    q = [math.radians(55.0) if i % 2 == 0 else 0.0 for i in range(8)]
    plant.reset(position=(0.08, 0.0, -1.0), q=q)
    node.on_start(0)
    perf = Perf()
    # tick 0 without a valid mocap frame: no estimator state yet, zero output
    sensors0 = {"robot/sensors": _messages(plant, 0)["robot/sensors"]}
    out = tick_outputs(node, 0, 0.0, _inputs(0, sensors0, perf))
    assert not node.started and not any(out["controller/desired"].thrust)
    err0 = np.linalg.norm(plant.state.position - [0, 0, -1.0])
    for tick in range(1, 500):
        msgs = _messages(plant, tick, valid=not (200 <= tick < 230))  # a 0.3 s mocap dropout
        out = tick_outputs(node, tick, tick * 0.01, _inputs(tick, msgs, perf))
        d, tel = out["controller/desired"], out["controller/telemetry"]
        assert tel.mocap_valid == (not (200 <= tick < 230))
        # what goes on the wire decodes back to the same message
        assert decode(Desired, encode(d), "controller/desired") == d
        assert decode(ControllerTelemetry, encode(tel), "controller/telemetry").tick == tick
        thrust = np.array(d.thrust)
        plant.step(np.clip(100 * thrust / 60.0, -100, 100), np.array(d.joint_torque), 0.01)
    assert node.mocap_invalid == 30 and node.ctrl.ekf.rejected["position"] == 0
    assert len(tel.sigma) == 14 and tel.budget_ns == 1_000_000 and tel.compute_ns > 0
    assert np.linalg.norm(plant.state.position - [0, 0, -1.0]) < 0.2 * err0
    assert np.allclose(tel.position_hat, plant.state.position, atol=2e-3)


def test_truth_observer_subscribes_to_truth():
    sc = {**SCENARIO, "controller": {**SCENARIO["controller"], "observer": "truth"}}
    node, _ = build(sc)
    assert "plant/truth" in node.subscriptions and ("plant/truth", 0, 1) in node.gates


def test_hosmo_observer_closes_the_loop_through_a_dropout():
    """observer = "hosmo" end to end in the node: (3.10)-(3.11) on [mocap position, robot Euler angles,
    joints], predicting through a 0.3 s mocap dropout; the telemetry names it and carries its estimate."""
    sc = {**SCENARIO, "controller": {"law": "gsta_adaptive", "preset": "table_6_1", "observer": "hosmo"}}
    node, _ = build(sc)
    assert node.ctrl.hosmo is not None and "plant/truth" not in node.subscriptions
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("ideal"))
    q = [math.radians(55.0) if i % 2 == 0 else 0.0 for i in range(8)]
    plant.reset(position=(0.03, 0.0, -1.0), q=q)
    node.on_start(0)
    perf = Perf()
    err0 = np.linalg.norm(plant.state.position - [0, 0, -1.0])
    verr = []
    for tick in range(0, 400):
        msgs = _messages(plant, tick, valid=not (200 <= tick < 230))
        out = tick_outputs(node, tick, tick * 0.01, _inputs(tick, msgs, perf))
        d, tel = out["controller/desired"], out["controller/telemetry"]
        if tick >= 300:
            verr.append(np.array(tel.zeta_hat[:3]) - plant.state.v)
        plant.step(np.clip(100 * np.array(d.thrust) / 60.0, -100, 100), np.array(d.joint_torque), 0.01)
        if tick == 229:  # end of the dropout: the prediction stayed within 5 mm of the truth
            assert np.allclose(tel.position_hat, plant.state.position, atol=5e-3)
    assert tel.observer == "hosmo" and len(tel.zeta_hat) == 14
    assert np.sqrt(np.mean(np.square(verr))) < 5e-3  # base linear velocity, RMS over the last second
    assert np.linalg.norm(plant.state.position - [0, 0, -1.0]) < 0.5 * err0


def test_after_tick_prepare_is_the_same_run_at_the_runners_tick_times():
    """Two nodes on the same inputs, tick times as the runner's clock gives them (k * a whole number of ns):
    one through on_tick + after_tick (telemetry, then Controller.prepare), one through on_tick alone. Their
    desired commands are the same bytes at every tick, at 100 Hz and at 300 Hz (where 1/300 s is not a
    whole number of ns), and the prepared reference and time update are the ones used."""
    from bus.clock import LockstepClock

    for hz in (100.0, 300.0):
        sc = {
            **SCENARIO,
            "rates": {"controller_hz": hz, "sensors_hz": hz, "mocap_hz": hz},
            "reference": {**SCENARIO["reference"], "times_s": [0.0, 0.05], "x_m": [0.0, 0.05]},
        }
        (a, _), (b, _) = build(sc), build(sc)
        clk = LockstepClock(1.0 / hz)
        plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("ideal"))
        c_shape = [math.radians(55.0) if i % 2 == 0 else 0.0 for i in range(8)]
        plant.reset(position=(0.05, 0.0, -1.0), q=c_shape)
        used = {"sample": 0}

        def counted(t, _f=a.ctrl._sample, _used=used):
            _used["sample"] += 1
            return _f(t)

        a.ctrl._sample = counted
        for tick in range(60):
            t = clk.t(tick)
            msgs = _messages(plant, tick)
            out_a = tick_outputs(a, tick, t, _inputs(tick, msgs, Perf()))
            out_b = b.on_tick(tick, t, _inputs(tick, msgs, Perf()))
            da, db = out_a["controller/desired"], out_b["controller/desired"]
            assert encode(da) == encode(db), (hz, tick)
            plant.step(np.clip(np.asarray(da.thrust) * 100.0 / 60.0, -100, 100), da.joint_torque, 1.0 / hz)
        # node a sampled its reference at tick 0, then once per tick in prepare (for the next tick), never
        # again inside the tick: 1 + 60
        assert used["sample"] == 61, (hz, used)
        assert a.ctrl._prepared_ref is not None and a.ctrl._predicted_s == clk.period_s


def test_telemetry_compute_counts_the_work_done_ahead():
    """A tick's compute_ns is its on_tick plus the estimation and reference done for it in the previous
    after_tick (Controller.prepare), here made 20 ms slow: the first tick, with no prepare before it, is not
    charged; every later one is."""
    import time

    node, _ = build(SCENARIO)
    plant = Plant(vehicle.eelume_2020(), PlantConfig.profile("ideal"))
    plant.reset(position=(0.0, 0.0, -1.0), q=[math.radians(55.0) if i % 2 == 0 else 0.0 for i in range(8)])

    def slow_prepare(t, dt, _f=node.ctrl.prepare):
        time.sleep(0.02)
        return _f(t, dt)

    node.ctrl.prepare = slow_prepare
    compute = []
    for tick in range(4):
        out = tick_outputs(node, tick, tick * 0.01, _inputs(tick, _messages(plant, tick), Perf()))
        compute.append(out["controller/telemetry"].compute_ns)
    assert compute[0] < 20_000_000 <= min(compute[1:]), compute
