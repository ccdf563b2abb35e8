"""The plant process: the robot and the water on the bus (thin wiring of `plant_emulator.Plant`).

``python -m plant_emulator --scenario RESOLVED.json --run-id ID`` reads ``[plant]`` (PlantConfig), the vehicle
(``[vehicle]``: plant_model or model, base_link), ``[rates]`` (controller_hz = the tick, sensors_hz,
truth_hz), ``[scenario]`` (mode, duration_s, seed), ``[reference]`` (the initial pose, see `initial_state`),
``[faults]`` and ``[bus]``.

Lockstep (docs/ARCHITECTURE.md): gates on ("driver/command", -1 - d), d = ``scenario.command_delay_ticks``
(default 0). Tick 0 publishes the initial state; tick k > 0 first steps the plant from t_{k-1} to t_k with
driver/command k-1-d (no command, i.e. zero thrust and torque or the joints held, while k-1-d < 0), then
publishes. With d = 0 that is the thesis's loop (the command computed from the state at t_{k-1} acts from
t_{k-1}); with d = 1 it acts one tick later (a computation delay), and the plant's step of tick k runs while
the rest of the chain computes command k-1 on the other core (the pipelined lockstep). Real time: the node
ticks at the tick rate on its own clock and steps over the time since its previous tick (skipped ticks
included) with the latest command (zero-order hold; zero before the first).

Publishes ``clock`` every tick, ``plant/truth`` and ``robot/sensors`` on the ticks of their rates. The sensors
are what Eelume Suite reports: the base link's orientation, q ⊗ Exp(δθ) with δθ ~ N(0, σ_θ² I), and the joint
angles plus N(0, σ_q²), seeded from ``scenario.seed`` and this node's name (σ: PlantConfig's
``sensor_noise_orientation_deg`` / ``sensor_noise_joint_deg``).

Faults of the scenario applied here, in sim time: "thruster_failure" (thruster `index` gives no thrust) and
"joint_failure" (joint `index` gets no torque; torque-mode joints only), from at_s for duration_s (0: to the
end).
"""

from __future__ import annotations

import math
import sys
import time
import zlib

import numpy as np

from bus import process
from bus.clock import base_ns, period_s
from bus.messages import ClockTick, DriverCommand, RobotSensors, Truth
from vehicle.so3 import euler_to_quaternion
from vehicle.so3 import quat_exp as _quat_exp
from vehicle.so3 import quat_multiply as _quat_mul

NAME = "plant_emulator"


def node_seed(seed: int, name: str = NAME) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), zlib.crc32(name.encode())])


def _first(value, default=0.0) -> float:
    if isinstance(value, (list, tuple)):
        return float(value[0]) if value else float(default)
    return float(default if value is None else value)


def initial_state(scenario: dict, nq: int) -> dict:
    """Reset arguments: the first set-point of ``[reference]`` (x_m, y_m, z_m, roll/pitch/yaw_deg: scalars or
    lists whose first entry is the start; ``q_deg`` one row or one row per time, or ``shape`` "c_shape"
    (joints 1, 3, 5, 7 at ``shape_angle_deg``, default 45; the default shape, as in controller.references)
    / "i_shape" (straight)). Missing positions and angles: origin at 1 m depth, level. The robot starts at
    rest at the start of its reference."""
    ref = scenario.get("reference", {}) or {}
    position = (_first(ref.get("x_m"), 0.0), _first(ref.get("y_m"), 0.0), _first(ref.get("z_m"), -1.0))
    rpy = [math.radians(_first(ref.get(k), 0.0)) for k in ("roll_deg", "pitch_deg", "yaw_deg")]
    if "q_deg" in ref and isinstance(ref["q_deg"], (list, tuple)) and ref["q_deg"]:
        first = ref["q_deg"][0]
        q = np.radians(first if isinstance(first, (list, tuple)) else ref["q_deg"])
    elif ref.get("shape", "c_shape") == "c_shape":  # controller.references' default too
        a = math.radians(float(ref.get("shape_angle_deg", 45.0)))
        q = np.array([a if i % 2 == 0 else 0.0 for i in range(nq)])
    else:
        q = np.zeros(nq)
    q = np.asarray(q, dtype=float)
    if q.shape != (nq,) or not np.all(np.isfinite(q)):
        raise ValueError(f"reference.q_deg: expected {nq} finite joint angles, got {q.tolist()}")
    return {"position": position, "quaternion": tuple(euler_to_quaternion(*rpy)), "q": q}


ACTUATOR_FAULTS = (
    "thruster_failure",
    "joint_failure",
    "thruster_stuck",
    "thruster_reversed",
    "joint_torque_limited",
)
"""Fault kinds the plant applies to its actuator inputs over their window of sim time."""


class PlantNode:
    name = NAME
    subscriptions = {"driver/command": DriverCommand}
    publications = {"plant/truth": Truth, "robot/sensors": RobotSensors, "clock": ClockTick}

    def __init__(
        self,
        plant,
        tick_hz: float,
        *,
        position_mode: bool = False,
        lockstep: bool = True,
        sensors_every: int = 1,
        truth_every: int = 1,
        seed=0,
        noise_orientation_rad: float = 0.0,
        noise_joint_rad: float = 0.0,
        faults=(),
        command_delay_ticks: int = 0,
        command_timeout_s: float = 0.0,
    ):
        d = command_delay_ticks
        if isinstance(d, bool) or not isinstance(d, int) or d < 0 or (d and not lockstep):
            raise ValueError(
                f"scenario.command_delay_ticks: expected a whole number >= 0 (lockstep only), got {d!r}"
            )
        self.delay = d
        self.gates = [("driver/command", -1 - self.delay)]
        self.pending: dict[int, DriverCommand] = {}  # lockstep: commands received, by tick, until used
        self.plant = plant
        self.rate_hz = float(tick_hz)
        self.period_s = period_s(self.rate_hz)  # whole nanoseconds, as every Clock (bus.clock)
        self.lockstep = lockstep
        self.sensors_every, self.truth_every = int(sensors_every), int(truth_every)
        self.rng = np.random.default_rng(seed)
        self.sigma_theta, self.sigma_q = float(noise_orientation_rad), float(noise_joint_rad)
        self.position_mode = bool(position_mode)  # 2016: joint inputs are angle references
        self.m = len(np.atleast_1d(plant.state.thrust))
        self.nq = len(plant.state.q)
        self.faults = [f for f in faults if f.get("kind") in ACTUATOR_FAULTS]
        self.env_faults = [f for f in faults if f.get("kind") in ("current_step", "sensor_freeze")]
        self._current0 = None  # the configured water current, restored when a current step ends
        self._frozen: RobotSensors | None = None
        for i, f in enumerate(faults):  # a fault that cannot act is refused by name, not ignored
            kind, index = f.get("kind"), int(f.get("index", -1))
            if kind == "joint_torque_limited" and self.position_mode:
                raise ValueError(
                    f"faults.events[{i}].kind: joint_torque_limited cannot act on position-mode "
                    "joints (the 2016 servos take angle references, not torques)"
                )
            if kind == "joint_torque_limited":
                kind = "joint_failure"  # same index check below
            if kind in ("thruster_stuck", "thruster_reversed"):
                kind = "thruster_failure"
            if kind == "thruster_failure" and not 0 <= index < self.m:
                raise ValueError(
                    f"faults.events[{i}].index: thruster {index} does not exist "
                    f"(the vehicle has {self.m} thrusters: 0..{self.m - 1})"
                )
            if kind == "joint_failure" and self.position_mode:
                raise ValueError(
                    f"faults.events[{i}].kind: joint_failure cannot act on position-mode joints "
                    f"(the 2016 servos take angle references, not torques)"
                )
            if kind == "joint_failure" and not 0 <= index < self.nq:
                raise ValueError(
                    f"faults.events[{i}].index: joint {index} does not exist "
                    f"(the vehicle has {self.nq} joints: 0..{self.nq - 1})"
                )
        self.start_ns = 0
        self.last_tick = 0
        self.steps = 0
        self.commands_used: list[int] = []
        self.last_command: DriverCommand | None = None
        self.commands_held = 0  # steps that held the last good command instead of an unusable one
        self.duplicates = 0  # lockstep: commands of a tick already received (or already used), ignored
        self.command_timeout_s = float(command_timeout_s)  # real time only (see PlantConfig)
        self.timeouts = 0  # times the command timeout zeroed the output
        self.timed_out = False
        self.said_misfit = False

    def on_start(self, start_ns: int) -> None:
        self.start_ns = 0 if self.lockstep else int(start_ns)

    def _inputs(self, cmd: DriverCommand | None, t: float) -> tuple[np.ndarray, np.ndarray]:
        if cmd is None:
            thrust = np.zeros(self.m)
            joints = self.plant.state.q.copy() if self.position_mode else np.zeros(self.nq)
        else:
            thrust = np.array(cmd.thruster_command, dtype=float)
            joints = np.array(cmd.joint_reference if self.position_mode else cmd.joint_torque, dtype=float)
        for f in self.faults:
            at, dur, i = float(f.get("at_s", 0.0)), float(f.get("duration_s", 0.0)), int(f.get("index", -1))
            if process.in_window(t, at, dur):
                kind, value = f["kind"], float(f.get("value", 0.0))
                if kind == "thruster_failure" and 0 <= i < self.m:
                    thrust[i] = 0.0
                elif kind == "thruster_stuck" and 0 <= i < self.m:
                    thrust[i] = value
                elif kind == "thruster_reversed" and 0 <= i < self.m:
                    thrust[i] = -thrust[i]
                elif kind == "joint_failure" and 0 <= i < self.nq and not self.position_mode:
                    joints[i] = 0.0
                elif kind == "joint_torque_limited" and 0 <= i < self.nq and not self.position_mode:
                    joints[i] = min(max(joints[i], -abs(value)), abs(value))
        return thrust, joints

    def _command(self, tick: int, inputs) -> DriverCommand | None:
        """The command for the step into tick k. Lockstep: driver/command k-1-d (None while k-1-d < 0); the
        runner starts tick k only once it has arrived. Real time: the latest (None before the first, and None
        when none has arrived for `command_timeout_s` of wall time: the ESCs' own timeout, zero output).

        An unusable command is not applied: one that arrived malformed (the runner met the gate, counted it
        and reported it once) or one whose arrays do not fit this robot (said once on stderr, i.e. the node's
        log). The last good command is held instead, and `commands_held` counts the step."""
        if self.lockstep:
            for r in inputs.new.get("driver/command", ()):  # what arrived since the previous tick
                if r.msg.tick in self.pending or r.msg.tick < tick - 1 - self.delay:
                    self.duplicates += 1  # a duplicate tick: the first received is used (as ops.analysis)
                    continue
                self.pending[r.msg.tick] = r.msg
            want = tick - 1 - self.delay
            for j in [j for j in self.pending if j < want]:
                del self.pending[j]
            if want < 0:
                return None
            cmd = self.pending.pop(want, None)
        else:
            r = inputs.latest.get("driver/command")
            if r is None:
                return None
            silent_s = (time.monotonic_ns() - r.recv_ns) * 1e-9
            if self.command_timeout_s and silent_s > self.command_timeout_s:
                if not self.timed_out:
                    self.timeouts += 1  # the ESCs' own timeout: no command for too long -> zero output
                    print(
                        f"{NAME}: no driver/command for {silent_s:.2f} s (timeout {self.command_timeout_s:g} "
                        "s): thrust and joint torque zero until commands return",
                        file=sys.stderr,
                        flush=True,
                    )
                self.timed_out = True
                return None
            self.timed_out = False
            cmd = r.msg
        if cmd is None or not self._fits(cmd):
            self.commands_held += 1
            return self.last_command
        self.last_command = cmd
        return cmd

    def _fits(self, cmd: DriverCommand) -> bool:
        joints = cmd.joint_reference if self.position_mode else cmd.joint_torque
        if len(cmd.thruster_command) == self.m and len(joints) == self.nq:
            return True
        if not self.said_misfit:
            self.said_misfit = True
            print(
                f"{NAME}: driver/command tick {cmd.tick}: {len(cmd.thruster_command)} thruster commands "
                f"and {len(joints)} joint values, expected {self.m} and {self.nq}; holding the last good "
                "command (counted in commands_held)",
                file=sys.stderr,
                flush=True,
            )
        return False

    def _environment(self, t: float) -> bool:
        """Apply a current step at sim time t (set, and restored at its end); whether the sensors are frozen."""
        frozen = False
        stepped = None
        for f in self.env_faults:
            if process.in_window(t, float(f.get("at_s", 0.0)), float(f.get("duration_s", 0.0))):
                if f["kind"] == "current_step":
                    stepped = [float(f.get("value", 0.0)), 0.0, 0.0]
                else:
                    frozen = True
        if stepped is not None and self._current0 is None:
            self._current0 = list(self.plant.config.current_m_s)
            self.plant.set_current(stepped)
        elif stepped is None and self._current0 is not None:
            self.plant.set_current(self._current0)
            self._current0 = None
        return frozen

    def on_tick(self, tick: int, t: float, inputs) -> dict:
        frozen = self._environment(tick * self.period_s) if self.env_faults else False
        if tick > 0:
            cmd = self._command(tick, inputs)
            t_prev = self.last_tick * self.period_s
            dt = (tick - self.last_tick) * self.period_s
            thrust, joints = self._inputs(cmd, t_prev)
            self.plant.step(thrust, joints, dt)
            self.steps += 1
            if cmd is not None:
                self.commands_used.append(cmd.tick)
        self.last_tick = tick
        sim_ns = round(tick * self.period_s * 1e9)
        # Put order = dict order. Lockstep: plant/truth first (the mocap bridge, next on the chain, gates on
        # it), then robot/sensors (the controller's other gate); the clock, which nobody on the chain waits
        # on, comes from after_tick.
        out: dict = {}
        s = self.plant.state
        if tick % self.truth_every == 0:
            out["plant/truth"] = truth_message(self.plant, tick)
        if tick % self.sensors_every == 0:
            sample_ns = sim_ns if self.lockstep else base_ns()
            noise = self.rng.standard_normal(3 + self.nq)
            quat = np.asarray(s.quaternion, dtype=float)
            if self.sigma_theta > 0.0:
                quat = _quat_mul(quat, _quat_exp(self.sigma_theta * noise[:3]))
                quat /= np.linalg.norm(quat)
            q = np.asarray(s.q, dtype=float) + self.sigma_q * noise[3:]
            if frozen and self._frozen is not None:  # sensor_freeze: the last sample again, new tick
                out["robot/sensors"] = RobotSensors(
                    tick=tick,
                    sample_ns=self._frozen.sample_ns,
                    quaternion=self._frozen.quaternion,
                    q=self._frozen.q,
                )
            else:
                out["robot/sensors"] = RobotSensors(
                    tick=tick, sample_ns=sample_ns, quaternion=quat.tolist(), q=q.tolist()
                )
                self._frozen = out["robot/sensors"]
        if not self.lockstep and "robot/sensors" in out:  # real time: the bridge works on delayed truth, the
            out = {"robot/sensors": out.pop("robot/sensors"), **out}  # controller (+2 ms) on these sensors
        return out

    def after_tick(self, tick: int, t: float) -> dict:
        """Once truth and sensors are on the wire: the clock, and the next step's first right-hand-side
        evaluation, which needs no command (`Plant.prepare`)."""
        out = {"clock": ClockTick(tick=tick, sim_ns=round(tick * self.period_s * 1e9))}
        self.plant.prepare()
        return out


def truth_message(plant, tick: int, **fields) -> Truth:
    """The ``plant/truth`` message of `plant`'s state at `tick` (every link's pose included); `fields`: e.g. a
    ``header`` (the runner stamps it otherwise)."""
    s = plant.state
    link_position, link_quaternion = plant.link_poses()
    return Truth(
        tick=tick,
        position=s.position.tolist(),
        quaternion=s.quaternion.tolist(),
        q=s.q.tolist(),
        v=s.v.tolist(),
        omega=s.omega.tolist(),
        qdot=s.qdot.tolist(),
        thrust=np.atleast_1d(s.thrust).tolist(),
        joint_torque=s.joint_torque.tolist(),
        link_position=link_position.tolist(),
        link_quaternion=link_quaternion.tolist(),
        **fields,
    )


def build(scenario: dict) -> tuple[PlantNode, dict]:
    """The node (with its Plant reset to the initial state) and the Runner keyword arguments."""
    import vehicle
    from bus.session import BusConfig
    from plant_emulator import Plant, PlantConfig

    rates = scenario.get("rates", {})
    tick_hz = float(rates.get("controller_hz", 100.0))
    veh = scenario.get("vehicle", {})
    desc = vehicle.description.from_section(veh, plant=True)
    section = dict(scenario.get("plant", {}))
    cfg = PlantConfig.from_mapping(section)
    plant = Plant(desc, cfg)
    plant.reset(**initial_state(scenario, desc.n_joints), t=0.0)
    sc = scenario.get("scenario", {})
    mode = sc.get("mode", "lockstep")
    lockstep = mode == "lockstep"
    node = PlantNode(
        plant,
        tick_hz,
        position_mode=desc.joint_mode == "position",
        lockstep=lockstep,
        sensors_every=process.every(tick_hz, float(rates.get("sensors_hz", tick_hz)), "sensors_hz"),
        truth_every=process.every(tick_hz, float(rates.get("truth_hz", tick_hz)), "truth_hz"),
        seed=node_seed(sc.get("seed", 0)),
        noise_orientation_rad=math.radians(cfg.sensor_noise_orientation_deg),
        noise_joint_rad=math.radians(cfg.sensor_noise_joint_deg),
        faults=scenario.get("faults", {}).get("events", ()),
        command_delay_ticks=sc.get("command_delay_ticks", 0),
        command_timeout_s=cfg.command_timeout_s,
    )
    duration = float(sc.get("duration_s", 60.0))
    kwargs = dict(
        mode=mode,
        tick_hz=tick_hz,
        bus=BusConfig.from_mapping(scenario.get("bus")).with_env(),
        duration_ticks=round(duration * tick_hz) + 1,
    )
    return node, kwargs


def report(node, runner) -> dict:
    s = node.plant.state
    return {
        "steps": node.steps,
        "t": float(s.t),
        "position": list(map(float, s.position)),
        "commands_held": node.commands_held,
        "duplicate_commands": node.duplicates,
        "command_timeouts": node.timeouts,
    }


def main(argv=None) -> int:
    """`python -m ...` (bus.process.main)."""
    return process.main(NAME, __doc__.splitlines()[0], build, report, argv)


if __name__ == "__main__":
    sys.exit(main())
