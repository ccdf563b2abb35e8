"""A real run's log without the bus: the real plant (plant_emulator.Plant, eelume_2020) driven by known
thruster commands and joint torques, its messages built as the plant node builds them, written by the real
recorder (ops.recorder.McapLog) with the Foxglove channels.
Shared by the Foxglove, ROS 2 export and Rerun tests."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

import vehicle
from bus import codec, keys
from bus import messages as bm
from ops.foxglove import FoxgloveScene
from ops.monitor_scene import Geometry
from ops.recorder import McapLog
from plant_emulator.node import truth_message

PERIOD = 0.01


def thrusts(k: int, m: int) -> np.ndarray:
    """Thruster commands at tick k: every thruster on, some in reverse, changing with time."""
    return np.array([40.0 * math.sin(0.05 * k + i) for i in range(m)])


def write_plant_log(
    path: str | Path, n: int = 60, run_id: str = "plog", scene_hz: float = 10.0
) -> list[dict]:
    """`n` ticks of the 2020 robot; returns the truth messages written (dicts, as the log holds them)."""
    from plant_emulator import Plant, PlantConfig

    desc = vehicle.eelume_2020()
    plant = Plant(desc, PlantConfig.profile("ideal"))
    q0 = [0.3, -0.2, 0.25, 0.1, -0.3, 0.2, 0.15, -0.1]
    plant.reset(position=(0.5, -0.2, -1.0), quaternion=(0.0, 0.0, math.sin(0.2), math.cos(0.2)), q=q0)
    m = len(desc.thrusters)
    log = McapLog(
        path,
        run_id,
        foxglove=FoxgloveScene(Geometry.from_description(desc), scene_hz=scene_hz),
        scenario=json.dumps({"scenario": {"name": "plant_log"}}).encode(),
    )
    truths = []
    z8 = [0.0] * 8
    event = keys.key(run_id, "ops/events")
    log.write(event, codec.encode(bm.OpsEvent(header=bm.Header(seq=0, source="ops"), kind="start")), 10**12)
    for k in range(n):
        s = plant.state
        stamp = round(k * PERIOD * 1e9)
        truth = truth_message(plant, k, header=bm.Header(seq=k, stamp_ns=stamp, source="plant"))
        tau = [float(k % 7), -1.0, 0.5, 0.1, -0.2, 0.3] + z8
        tel = bm.ControllerTelemetry(
            header=bm.Header(seq=k, stamp_ns=stamp, source="controller"),
            tick=k,
            law="gsta_adaptive",
            observer="ekf",
            sigma=[0.01 * k] * 14,
            k1=[1.0] * 14,
            k2=[2.0] * 14,
            position_d=[0.5, -0.2, -1.0],
            quaternion_d=[0.0, 0.0, math.sin(0.2), math.cos(0.2)],
            q_d=q0,
            zeta_d=[0.0] * 14,
            position_hat=s.position.tolist(),
            quaternion_hat=s.quaternion.tolist(),
            q_hat=s.q.tolist(),
            zeta_hat=[0.0] * 14,
            tau=tau,
            wrench_error=[0.0] * 6,
            compute_ns=100_000,
            budget_ns=1_000_000,
        )
        cmd = thrusts(k, m)
        torque = [2.0 * math.sin(0.1 * k + j) for j in range(8)]
        des = bm.Desired(
            header=bm.Header(seq=k, stamp_ns=stamp, source="controller"),
            tick=k,
            thrust=cmd.tolist(),
            joint_torque=torque,
            joint_reference=z8,
        )
        mocap = bm.MocapPose(
            header=bm.Header(seq=k, stamp_ns=stamp, source="mocap"),
            tick=k,
            frame=k,
            sample_ns=stamp,
            valid=k % 10 != 3,
            position=s.position.tolist(),
            quaternion=s.quaternion.tolist(),
            reason="" if k % 10 != 3 else "dropout",
        )
        clock = bm.ClockTick(header=bm.Header(seq=k, stamp_ns=stamp, source="plant"), tick=k, sim_ns=stamp)
        for suffix, msg in (
            ("plant/truth", truth),
            ("clock", clock),
            ("mocap/pose", mocap),
            ("controller/desired", des),
            ("controller/telemetry", tel),
        ):
            log.write(keys.key(run_id, suffix), codec.encode(msg), recv_ns=10**12 + k)
        truths.append(json.loads(codec.encode(truth)))
        plant.step(cmd, np.asarray(torque), PERIOD)
    stop = bm.OpsEvent(
        header=bm.Header(seq=1, stamp_ns=round(n * PERIOD * 1e9), source="ops"),
        kind="stop",
        text="duration reached",
    )
    log.write(event, codec.encode(stop), 10**12 + n)
    log.finish()
    return truths
