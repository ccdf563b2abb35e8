"""The controller process: sensors + mocap -> `controller/desired` + telemetry (wiring of core.Controller).

``python -m controller --scenario RESOLVED.json --run-id ID`` reads ``[controller]`` (ControllerConfig),
``[vehicle]`` (``model``: the nominal vehicle the controller believes, base_link), ``[rates]`` (controller_hz
= the tick, sensors_hz, mocap_hz, truth_hz), ``[reference]`` (controller.references.Schedule), ``[scenario]``
(mode, duration_s) and ``[bus]``.

Lockstep (docs/ARCHITECTURE.md step 3): tick k waits for ``robot/sensors`` k and ``mocap/pose`` k on the ticks
their rates schedule, then publishes ``controller/desired`` k (on_tick) and, once that is on the wire,
``controller/telemetry`` k (after_tick: nobody on the chain waits for it). Real time: the
node ticks on its own clock with the latest inputs (zero-order hold); inputs older than
``controller.max_input_age_s`` are dropped for that tick and listed in ``telemetry.stale``. An invalid mocap
frame (``valid=false``) is not used: the EKF predicts through it. The mocap exposure age (tick time minus
``sample_ns``) goes to the EKF's latency compensation.

Observer: ``controller.observer`` = "ekf" (the 2020 rig's) or "hosmo" ((3.10)-(3.11) on the measured pose,
docs/controllers.md "The HOSMO as the controller's observer"); both take the same inputs.
Start-up: until the first robot/sensors message and valid mocap frame the estimator has no state, and the
node publishes zero thrust and zero joint torque. Observer "truth" (the thesis's simulations with true
velocities) subscribes to ``plant/truth``: a simulation-only mode that the lab rig cannot have.
Position-mode joints (2016): ``joint_reference`` carries the reference joint angles q_d (Section 2.3.1).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from bus import clock, process
from bus.messages import ControllerTelemetry, Desired, MocapPose, RobotSensors, Truth
from controller.config import ControllerConfig
from controller.core import Controller, Measurements

NAME = "controller"


class ControllerNode:
    name = NAME
    publications = {"controller/desired": Desired, "controller/telemetry": ControllerTelemetry}

    def __init__(
        self,
        description,
        config: ControllerConfig,
        schedule,
        tick_hz: float = 100.0,
        *,
        sensors_every: int = 1,
        mocap_every: int = 1,
        truth_every: int = 1,
        lockstep: bool = True,
    ):
        self.config = config
        self.ctrl = Controller(description, config, schedule)
        self.rate_hz = float(tick_hz)
        self.period_s = clock.period_s(self.rate_hz)  # the runner's: tick k is at exactly k * period_s
        self.lockstep = lockstep
        self.position_mode = description.joint_mode == "position"
        self.truth_mode = config.observer in ("truth", "truth-velocity")
        self.subscriptions = {"robot/sensors": RobotSensors, "mocap/pose": MocapPose}
        self.gates = [("robot/sensors", 0, int(sensors_every)), ("mocap/pose", 0, int(mocap_every))]
        if self.truth_mode:
            self.subscriptions["plant/truth"] = Truth
            self.gates.append(("plant/truth", 0, int(truth_every)))
        self.m, self.nq = self.ctrl.f_max.size, self.ctrl.nq
        self.started = False
        self.last_tick: int | None = None
        self.start_ns = 0
        self.ticks = 0
        self.mocap_invalid = 0
        self._pending = None  # what after_tick turns into this tick's telemetry
        self.prepared_ns = 0  # wall time of the previous after_tick's Controller.prepare

    def on_start(self, start_ns: int) -> None:
        self.start_ns = 0 if self.lockstep else int(start_ns)

    def _now_ns(self, t: float) -> int:
        return round(t * 1e9) if self.lockstep else clock.base_ns()

    def on_tick(self, tick: int, t: float, inputs) -> dict:
        t0 = time.perf_counter_ns()
        now_ns = self._now_ns(t)
        stale, ages = [], {}
        fresh = {}
        for suffix in self.subscriptions:
            r = inputs.latest.get(suffix)
            if r is None:
                continue
            ages[suffix] = int(r.age_ns)
            if r.stale or (not self.lockstep and r.age_ns * 1e-9 > self.config.max_input_age_s):
                stale.append(suffix)
            elif not self.lockstep or inputs.new.get(suffix):
                fresh[suffix] = r.msg
        sensors = fresh.get("robot/sensors")
        mocap = fresh.get("mocap/pose")
        mocap_valid = mocap is not None and mocap.valid
        if mocap is not None and not mocap.valid:
            self.mocap_invalid += 1
        truth = None
        if self.truth_mode:
            tr = fresh.get("plant/truth") or inputs["plant/truth"]
            if tr is not None:
                truth = (np.concatenate([tr.position, tr.quaternion, tr.q]),
                         np.concatenate([tr.v, tr.omega, tr.qdot]))  # fmt: skip
        if not self.started:
            x0 = None
            if self.truth_mode and truth is not None:
                x0 = truth[0]
            elif sensors is not None and mocap_valid:
                x0 = np.concatenate([mocap.position, sensors.quaternion, sensors.q])
            if x0 is None:
                return self._zero(tick, t0, ages, stale, mocap_valid)
            self.ctrl.reset(x0, None, t)
            self.started = True
            self.last_tick = tick
        # whole ticks (in real time, skipped ones too): the same dt, bit for bit, as prepare() predicted by
        dt = max(tick - self.last_tick, 1) * self.period_s if self.last_tick is not None else self.period_s
        self.last_tick = tick
        meas = Measurements(
            quaternion=None if sensors is None else np.asarray(sensors.quaternion, dtype=float),
            q=None if sensors is None else np.asarray(sensors.q, dtype=float),
            position=np.asarray(mocap.position, dtype=float) if mocap_valid else None,
            position_age_s=max(0.0, (now_ns - mocap.sample_ns) * 1e-9) if mocap_valid else 0.0,
        )
        out = self.ctrl.tick(t, dt, meas, truth)
        self.ticks += 1
        ref = out.reference
        joint_ref = np.asarray(ref.q, dtype=float) if self.position_mode else np.zeros(self.nq)
        desired = Desired(
            tick=tick,
            thrust=out.thrust.tolist(),
            joint_torque=out.joint_torque.tolist(),
            joint_reference=joint_ref.tolist(),
        )
        compute_ns = time.perf_counter_ns() - t0 + self.prepared_ns  # with its part done ahead (after_tick)
        self.prepared_ns = 0
        self._pending = (tick, out, ages, stale, mocap_valid, inputs.perf, compute_ns)
        return {"controller/desired": desired}

    def after_tick(self, tick: int, t: float) -> dict:
        """Once controller/desired is on the wire: the tick's telemetry, then the next tick's time update and
        reference (`Controller.prepare`), timed: the next tick's compute_ns is its on_tick plus this."""
        pending, self._pending = self._pending, None
        if pending is None:
            return {}
        if isinstance(pending, dict):  # before the estimator has a state (`_zero`)
            return pending
        out = self._telemetry(*pending)
        t1 = time.perf_counter_ns()
        self.ctrl.prepare((tick + 1) * self.period_s, self.period_s)
        self.prepared_ns = time.perf_counter_ns() - t1  # counted in the next tick's compute_ns
        return out

    def _telemetry(self, tick, out, ages, stale, mocap_valid, perf, compute_ns) -> dict:
        ref = out.reference
        x, z = out.x_hat, out.zeta_hat
        zeta_d = np.asarray(getattr(ref, "zeta_d", np.zeros(6 + self.nq)), dtype=float)
        telemetry = ControllerTelemetry(
            tick=tick, law=self.config.law, observer=self.config.observer,
            sigma=np.asarray(out.sigma, float).tolist(), k1=np.asarray(out.k1, float).tolist(),
            k2=np.asarray(out.k2, float).tolist(),
            position_d=np.asarray(ref.position, float).tolist(),
            quaternion_d=np.asarray(ref.quaternion, float).tolist(),
            q_d=np.asarray(ref.q, float).tolist(), zeta_d=zeta_d.tolist(),
            position_hat=x[:3].tolist(), quaternion_hat=x[3:7].tolist(), q_hat=x[7:].tolist(),
            zeta_hat=z.tolist(),
            tau=np.asarray(out.tau, float).tolist(), wrench_error=out.wrench_error.tolist(),
            task_error=[np.asarray(e, float).tolist() for e in out.task_error],
            compute_ns=int(compute_ns), budget_ns=round(self.config.budget_s * 1e9),
            deadline_misses=int(perf.deadline_misses), ticks_skipped=int(perf.ticks_skipped),
            input_age_ns=ages, stale=stale, mocap_valid=bool(mocap_valid),
        )  # fmt: skip
        return {"controller/telemetry": telemetry}

    def _zero(self, tick, t0, ages, stale, mocap_valid) -> dict:
        """Before the estimator has a state: zero thrust and torque (and the telemetry says so)."""
        zeros14, zq = [0.0] * (6 + self.nq), [0.0] * self.nq
        desired = Desired(tick=tick, thrust=[0.0] * self.m, joint_torque=zq, joint_reference=zq)
        telemetry = ControllerTelemetry(
            tick=tick, law=self.config.law, observer=self.config.observer, sigma=zeros14, k1=[], k2=[],
            position_d=[0.0] * 3, quaternion_d=[0.0, 0.0, 0.0, 1.0], q_d=zq, zeta_d=zeros14,
            position_hat=[0.0] * 3, quaternion_hat=[0.0, 0.0, 0.0, 1.0], q_hat=zq, zeta_hat=zeros14,
            tau=zeros14, wrench_error=[0.0] * 6, compute_ns=time.perf_counter_ns() - t0,
            budget_ns=round(self.config.budget_s * 1e9), input_age_ns=ages, stale=stale,
            mocap_valid=bool(mocap_valid),
        )  # fmt: skip
        self._pending = {"controller/telemetry": telemetry}
        return {"controller/desired": desired}


def build(scenario: dict) -> tuple[ControllerNode, dict]:
    """The node and the Runner keyword arguments for a resolved scenario."""
    import vehicle
    from bus.session import BusConfig
    from controller.references import Schedule

    rates = scenario.get("rates", {})
    tick_hz = float(rates.get("controller_hz", 100.0))
    cfg = ControllerConfig.from_mapping(scenario.get("controller", {}))
    veh = scenario.get("vehicle", {})
    desc = vehicle.description.from_section(veh)
    schedule = Schedule.from_mapping(scenario.get("reference", {}))
    mode = scenario.get("scenario", {}).get("mode", "lockstep")
    lockstep = mode == "lockstep"
    node = ControllerNode(
        desc, cfg, schedule, tick_hz, lockstep=lockstep,
        sensors_every=process.every(tick_hz, float(rates.get("sensors_hz", tick_hz)), "sensors_hz"),
        mocap_every=process.every(tick_hz, float(rates.get("mocap_hz", tick_hz)), "mocap_hz"),
        truth_every=process.every(tick_hz, float(rates.get("truth_hz", tick_hz)), "truth_hz"),
    )  # fmt: skip
    duration = float(scenario.get("scenario", {}).get("duration_s", 60.0))
    kwargs = dict(
        mode=mode,
        tick_hz=tick_hz,
        bus=BusConfig.from_mapping(scenario.get("bus")).with_env(),
        duration_ticks=round(duration * tick_hz) + 1,
        max_input_age_s=cfg.max_input_age_s,
    )
    return node, kwargs


def report(node, runner) -> dict:
    return {
        "controlled": node.ticks,
        "mocap_invalid": node.mocap_invalid,
        "ekf_rejected": node.ctrl.ekf.rejected,
        **runner.perf.summary(),
    }


def main(argv=None) -> int:
    """`python -m ...` (bus.process.main)."""
    return process.main(NAME, __doc__.splitlines()[0], build, report, argv)


if __name__ == "__main__":
    sys.exit(main())
