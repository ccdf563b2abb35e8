"""The thruster driver process: `controller/desired` → `driver/command` (thin wiring of `driver.Driver`).

``python -m thruster_driver --scenario RESOLVED.json --run-id ID`` reads ``[driver]``, the vehicle
(``[vehicle]`` plant_model/model: thruster count and maximum thrust, joint torque limit), ``[rates]``
(controller_hz = the tick), ``[scenario]`` (mode, duration_s) and ``[bus]``.

Lockstep: gates on ("controller/desired", 0); the desired command's age is sim time (its stamp is its tick's
time), so the watchdog trips only when desired messages are rejected for longer than the timeout. Real time:
the node ticks at ``driver.rate_hz`` on its own clock and the age is wall time since the controller published.
Arm/disarm: ``ops/control`` kind "arm"/"disarm" addressed to this node (or to every node), each change
reported on ``ops/events``; the driver starts disarmed. In real time a watchdog trip while armed disarms
(latched, ``driver.latch_watchdog``) until ops arms again. Watchdog trips and
re-arms, and rejected desired messages (the first, then every 100th), are reported on ``ops/events`` as
kind "info" (kind "error" would end the run).
"""

from __future__ import annotations

import sys

import numpy as np

from bus import process
from bus.clock import base_ns
from bus.messages import Desired, DriverCommand, OpsEvent

from .config import DriverConfig
from .driver import Driver

NAME = "thruster_driver"


class DriverNode:
    name = NAME
    subscriptions = {"controller/desired": Desired, "ops/control": OpsEvent}
    publications = {"driver/command": DriverCommand}
    gates = [("controller/desired", 0)]

    def __init__(
        self, config: DriverConfig, m: int, nq: int, f_max=None, torque_limit=None, lockstep: bool = True
    ):
        self.driver = Driver(config, m, nq, f_max, torque_limit, latch=not lockstep and config.latch_watchdog)
        self.rate_hz = config.rate_hz
        self.lockstep = lockstep
        self.start_ns = 0
        self._reported_rejections = 0

    def on_start(self, start_ns: int) -> None:
        self.start_ns = 0 if self.lockstep else int(start_ns)

    def _seconds(self, stamp_ns: int) -> float:
        return (stamp_ns - self.start_ns) * 1e-9

    def on_tick(self, tick: int, t: float, inputs) -> dict:
        d = self.driver
        events = []
        for r in inputs.new.get("ops/control", ()):
            ev = r.msg
            if ev.node in ("", NAME) and ev.kind in ("arm", "disarm"):
                was = d.armed
                d.arm() if ev.kind == "arm" else d.disarm()
                if d.armed != was:
                    events.append(
                        OpsEvent(
                            kind="info",
                            node=NAME,
                            tick=tick,
                            text=f"{ev.kind}ed: {ev.text or ev.kind + ' from ops'}",
                        )
                    )
        now = t if self.lockstep else self._seconds(base_ns())
        for r in inputs.new.get("controller/desired", ()):
            m = r.msg
            if not d.accept(
                self._seconds(m.header.stamp_ns), m.thrust, m.joint_torque, m.joint_reference, now=now
            ):
                if d.rejected == 1 or d.rejected % 100 == 0:
                    events.append(
                        OpsEvent(
                            kind="info",
                            node=NAME,
                            tick=tick,
                            text=f"rejected desired #{d.rejected} (tick {m.tick}): "
                            f"{d.last_rejection}; holding the last good command",
                        )
                    )
        command, torque, reference, stale, age, event = d.step(now)
        if event:
            latched = (
                "; disarmed until the operator re-arms (ops arm)" if event == "tripped" and d.latched else ""
            )
            events.append(
                OpsEvent(
                    kind="info",
                    node=NAME,
                    tick=tick,
                    text=f"watchdog {event}: desired age {age:.3f} s "
                    f"(timeout {d.watchdog.timeout_s:g} s){latched}",
                )
            )
        cmd = DriverCommand(
            tick=tick,
            thruster_command=command,
            joint_torque=torque,
            joint_reference=reference,
            armed=d.armed,
            watchdog=stale,
            desired_age_ns=int(round(age * 1e9)),
        )
        if events:
            return {"driver/command": cmd, "ops/events": events}
        return {"driver/command": cmd}


def duration_ticks(scenario: dict, tick_hz: float, rate_hz: float, lockstep: bool) -> int:
    """Ticks 0..N with t_N = duration (lockstep counts the run's ticks, real time the node's own)."""
    duration = float(scenario.get("scenario", {}).get("duration_s", 60.0))
    return round(duration * (tick_hz if lockstep else rate_hz)) + 1


def build(scenario: dict) -> tuple[DriverNode, dict]:
    """The node and the Runner keyword arguments for a resolved scenario."""
    import vehicle
    from bus.session import BusConfig

    rates = scenario.get("rates", {})
    tick_hz = float(rates.get("controller_hz", 100.0))
    section = dict(scenario.get("driver", {}))
    section.setdefault("rate_hz", tick_hz)
    cfg = DriverConfig.from_mapping(section)
    veh = scenario.get("vehicle", {})
    desc = vehicle.description.from_section(veh, plant=True)
    mode = scenario.get("scenario", {}).get("mode", "lockstep")
    lockstep = mode == "lockstep"
    f_max = np.array([th.max_thrust_n for th in desc.thrusters])
    node = DriverNode(cfg, desc.n_thrusters, desc.n_joints, f_max, desc.joint_torque_limit_nm, lockstep)
    kwargs = dict(
        mode=mode,
        tick_hz=tick_hz,
        bus=BusConfig.from_mapping(scenario.get("bus")).with_env(),
        duration_ticks=duration_ticks(scenario, tick_hz, cfg.rate_hz, lockstep),
    )
    return node, kwargs


def report(node, runner) -> dict:
    d = node.driver
    return {"accepted": d.accepted, "rejected": d.rejected, "watchdog_trips": d.watchdog.trips}


def main(argv=None) -> int:
    """`python -m ...` (bus.process.main)."""
    return process.main(NAME, __doc__.splitlines()[0], build, report, argv)


if __name__ == "__main__":
    sys.exit(main())
