"""A toy loop on the real bus, with the lockstep topology of the rig (for the tests and the benchmarks; not
part of the library).

``python tests/toy_chain.py ROLE --run-id ID [--mode lockstep|realtime] [--ticks N] [--rate-hz R] [--seed S]``

- ``plant``: gates on ("driver/command", -1); integrates q' = joint torque (explicit Euler) plus seeded noise;
  publishes ``robot/sensors``, ``clock`` and ``plant/truth``.
- ``mocap``: gates on ("plant/truth", 0); publishes ``mocap/pose`` (the true pose, for timing only; nothing
  in real time until the first truth has arrived).
- ``controller``: gates on ("robot/sensors", 0) (and ("mocap/pose", 0) with ``--with-mocap``); publishes
  ``controller/desired`` with torque -gain * q.
- ``driver``: gates on ("controller/desired", 0); clamps to +-16 Nm; publishes ``driver/command``.

On exit each prints one JSON line to stdout: node, ticks, the perf summary and a SHA-256 digest of every
payload it consumed and published, so tests can check that a lockstep run is deterministic. The bus endpoints
come from AIAUV_ZENOH_LISTEN / AIAUV_ZENOH_CONNECT.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

import numpy as np

from bus.codec import encode
from bus.messages import N_LINKS, NQ, ClockTick, Desired, DriverCommand, MocapPose, RobotSensors, Truth
from bus.node import Runner
from bus.session import BusConfig


class _Base:
    gates: list = []

    def __init__(self, rate_hz: float, overrun_s: float = 0.0):
        self.rate_hz = rate_hz
        self.overrun_s = overrun_s
        self.digest = hashlib.sha256()
        self.ticks_seen: list[int] = []

    def _consume(self, inputs, suffix):
        for r in inputs.new.get(suffix, ()):
            self.digest.update(encode(r.msg))

    def _emit(self, out):
        for msg in out.values():
            self.digest.update(encode(msg, check=False))  # before the runner fills the header
        if self.overrun_s:
            time.sleep(self.overrun_s)
        return out


class Plant(_Base):
    name = "plant"
    subscriptions = {"driver/command": DriverCommand}
    publications = {"robot/sensors": RobotSensors, "clock": ClockTick, "plant/truth": Truth}
    gates = [("driver/command", -1)]

    def __init__(self, rate_hz: float, seed: int, overrun_s: float = 0.0):
        super().__init__(rate_hz, overrun_s)
        self.rng = np.random.default_rng(seed)
        self.q = self.rng.normal(0.0, 0.3, NQ)
        self.dt = 1.0 / rate_hz

    def on_tick(self, tick, t, inputs):
        self._consume(inputs, "driver/command")
        cmd = inputs["driver/command"]
        if tick > 0 and cmd is not None:
            self.q = self.q + self.dt * np.asarray(cmd.joint_torque) + self.rng.normal(0.0, 1e-3, NQ)
        self.ticks_seen.append(tick)
        return self._emit(
            {
                "robot/sensors": RobotSensors(
                    tick=tick, sample_ns=round(t * 1e9), quaternion=[0.0, 0.0, 0.0, 1.0], q=self.q
                ),
                "clock": ClockTick(tick=tick, sim_ns=round(t * 1e9)),
                "plant/truth": Truth(
                    tick=tick,
                    position=[0.0, 0.0, -1.0],
                    quaternion=[0.0, 0.0, 0.0, 1.0],
                    q=self.q,
                    v=[0.0] * 3,
                    omega=[0.0] * 3,
                    qdot=[0.0] * NQ,
                    thrust=[0.0] * 12,
                    joint_torque=[0.0] * NQ,
                    link_position=[[0.0, 0.0, -1.0]] * N_LINKS,
                    link_quaternion=[[0.0, 0.0, 0.0, 1.0]] * N_LINKS,
                ),
            }
        )


class Mocap(_Base):
    name = "mocap"
    subscriptions = {"plant/truth": Truth}
    publications = {"mocap/pose": MocapPose}
    gates = [("plant/truth", 0)]

    def on_tick(self, tick, t, inputs):
        self._consume(inputs, "plant/truth")
        tr = inputs["plant/truth"]
        self.ticks_seen.append(tick)
        if tr is None:  # real time, before the first truth: no frame yet
            return None
        pose = MocapPose(
            tick=tick,
            frame=tick,
            sample_ns=tr.header.stamp_ns,
            valid=True,
            position=tr.position,
            quaternion=tr.quaternion,
        )
        return self._emit({"mocap/pose": pose})


class Controller(_Base):
    name = "controller"
    subscriptions = {"robot/sensors": RobotSensors}
    publications = {"controller/desired": Desired}
    gates = [("robot/sensors", 0)]

    def __init__(self, rate_hz: float, overrun_s: float = 0.0, with_mocap: bool = False):
        super().__init__(rate_hz, overrun_s)
        if with_mocap:  # the rig's topology: also gate on the mocap frame of the tick
            self.subscriptions = {**self.subscriptions, "mocap/pose": MocapPose}
            self.gates = [*self.gates, ("mocap/pose", 0)]

    def on_tick(self, tick, t, inputs):
        self._consume(inputs, "robot/sensors")
        s = inputs["robot/sensors"]
        q = np.zeros(NQ) if s is None else np.asarray(s.q)
        self.ticks_seen.append(tick)
        return self._emit(
            {
                "controller/desired": Desired(
                    tick=tick, thrust=[0.0] * 12, joint_torque=-5.0 * q, joint_reference=[0.0] * NQ
                )
            }
        )


class Driver(_Base):
    name = "driver"
    subscriptions = {"controller/desired": Desired}
    publications = {"driver/command": DriverCommand}
    gates = [("controller/desired", 0)]

    def on_tick(self, tick, t, inputs):
        self._consume(inputs, "controller/desired")
        d = inputs.latest.get("controller/desired")
        tau = np.zeros(NQ) if d is None else np.clip(d.msg.joint_torque, -16.0, 16.0)
        self.ticks_seen.append(tick)
        return self._emit(
            {
                "driver/command": DriverCommand(
                    tick=tick,
                    thruster_command=[0.0] * 12,
                    joint_torque=tau,
                    joint_reference=[0.0] * NQ,
                    armed=True,
                    watchdog=False,
                    desired_age_ns=0 if d is None else d.age_ns,
                )
            }
        )


ROLES = {"plant": Plant, "mocap": Mocap, "controller": Controller, "driver": Driver}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python tests/toy_chain.py", description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=sorted(ROLES))
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--ticks", type=int, default=None, help="stop after this many ticks (default: run on)")
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--overrun-s", type=float, default=0.0, help="sleep this long in every on_tick")
    ap.add_argument("--no-wait-start", action="store_true", help="start at once, without the start event")
    ap.add_argument("--lockstep-timeout-s", type=float, default=10.0)
    ap.add_argument("--with-mocap", action="store_true", help="controller: also gate on mocap/pose")
    args = ap.parse_args(argv)
    cls = ROLES[args.role]
    if cls is Plant:
        node = cls(args.rate_hz, args.seed, args.overrun_s)
    elif cls is Controller:
        node = cls(args.rate_hz, args.overrun_s, args.with_mocap)
    else:
        node = cls(args.rate_hz, args.overrun_s)
    bus = BusConfig(lockstep_timeout_s=args.lockstep_timeout_s).with_env()
    runner = Runner(
        node, args.run_id, args.mode, bus=bus, duration_ticks=args.ticks, wait_start=not args.no_wait_start
    )
    code = runner.run()
    report = {
        "node": node.name,
        "code": code,
        "ticks": runner.perf.ticks,
        "first": node.ticks_seen[:1],
        "last": node.ticks_seen[-1:],
        "digest": node.digest.hexdigest(),
        "seq": runner.outlet.seq,
        "perf": runner.perf.summary(),
        "stop_reason": runner.stop_reason,
    }
    if args.mode == "realtime":
        report["lateness_ns"] = list(runner.clock.lateness_ns)
    print(json.dumps(report), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
