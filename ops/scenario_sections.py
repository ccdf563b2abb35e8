"""The scenario sections owned by ops (``[scenario]``, ``[vehicle]``, ``[rates]``, ``[faults]``), loaded with
``bus.config.from_mapping`` like every package's section; see `ops.scenario` for the whole file."""

from __future__ import annotations

from dataclasses import dataclass

from bus.config import ConfigError, field

VEHICLE_MODELS = ("eelume_2020", "eelume_2016", "eelume_2016_short")
MODES = ("lockstep", "realtime")
TRANSPORTS = ("zenoh", "inproc")
"""``scenario.transport``: the rig's processes over Zenoh, or its nodes in one process (`ops.inproc`)."""
NODES = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver", "recorder", "monitor")
FAULT_KINDS = (
    "kill",
    "pause",
    "mocap_blackout",
    "thruster_failure",
    "joint_failure",
    "thruster_stuck",
    "thruster_reversed",
    "joint_torque_limited",
    "current_step",
    "sensor_freeze",
    "mocap_outliers",
    "mocap_frozen",
)
PROCESS_FAULTS = ("kill", "pause")
"""Faults the launcher applies to a child process itself; the others are announced on ``ops/events`` as
``kind="fault"`` (text = the fault as JSON) for the node concerned to act on."""


@dataclass(frozen=True)
class ScenarioSection:
    """``[scenario]``: what the run is and how long it lasts."""

    name: str = field("", doc="short identifier (also the file's stem)")
    description: str = field("", doc="one line for `ops scenarios`")
    thesis: str = field("", doc="where in Borlaug (2020) the case comes from")
    reconstruction: str = field("", doc="which numbers are ours, not the thesis's")
    duration_s: float = field(60.0, min=0.01, max=1.0e5, doc="sim time of the run [s]")
    seed: int = field(0, min=0, max=2**63 - 1, doc="master seed of every random thing in the run")
    mode: str = field("lockstep", choices=MODES, doc="lockstep (deterministic) or realtime")
    command_delay_ticks: int = field(
        0,
        min=0,
        max=10,
        doc="lockstep only: the plant applies the command of tick k-d over step k -> k+1 "
        "(0: the thesis's loop; 1: one tick of computation delay, the plant's step beside the rest of the "
        "chain)",
    )
    transport: str = field(
        "zenoh",
        choices=TRANSPORTS,
        doc="zenoh (one process per node) or inproc (the "
        "same nodes in one process, no bus; lockstep only; ops.inproc)",
    )
    start_timeout_s: float = field(30.0, min=0.5, max=600.0, doc="wall time to wait for every node's token")
    stall_timeout_s: float = field(5.0, min=0.1, max=600.0, doc="wall time without clock progress = stalled")
    hang_timeout_s: float = field(
        0.8,
        min=0.0,
        max=60.0,
        doc="real time: a rig node whose output topic is silent this long [s, wall] "
        "is hung (0 = off); 0.8 s finds a hang within 1 s and stays clear of a loaded host's hiccups",
    )

    def __post_init__(self):
        if not self.name.strip():
            raise ConfigError("scenario.name", "must be a non-empty string")
        if self.command_delay_ticks and self.mode != "lockstep":
            raise ConfigError(
                "scenario.command_delay_ticks",
                "applies to lockstep only (in real time the "
                f"delay is the wall clock's); got {self.command_delay_ticks} with mode = "
                f"{self.mode!r}",
            )
        if self.transport == "inproc" and self.mode != "lockstep":
            raise ConfigError(
                "scenario.transport",
                f"'inproc' runs lockstep only, got mode = {self.mode!r} "
                "(a real-time run needs transport = 'zenoh')",
            )
        if any(c in self.name for c in "/*?# "):
            raise ConfigError(
                "scenario.name", f"must not contain '/', '*', '?', '#' or spaces: {self.name!r}"
            )


@dataclass(frozen=True)
class VehicleSection:
    """``[vehicle]``: the robot the controller believes in (``model``) and the one the plant plays
    (``plant_model``, default the same: Table 7.1's shorter links are a plant-only change)."""

    model: str = field("eelume_2020", choices=VEHICLE_MODELS, doc="nominal vehicle description")
    base_link: int = field(5, min=1, max=9, doc="link whose pose is the base of the tree (mocap markers)")
    plant_model: str = field("", choices=("", *VEHICLE_MODELS), doc="plant's own description ('' = model)")
    joint_mode: str = field(
        "",
        choices=("", "torque", "position"),
        doc="joints driven by the law's torque or held by their P servo ('' = the "
        "model's: torque 2020, position 2016); Section 7.4 drives the 2016 joints by "
        "torque",
    )
    max_thrust_n: float = field(
        0.0,
        min=0.0,
        max=1000.0,
        doc="every thruster's limit [N] (0 = the model's: 60 N 2020, 50 N 2016); Section 7.4: 100 N",
    )
    joint_torque_limit_nm: float = field(
        0.0,
        min=0.0,
        max=1000.0,
        doc="every joint's torque limit [Nm] (0 = the model's: 16 Nm; the thesis gives none for 2016)",
    )

    @property
    def plant(self) -> str:
        return self.plant_model or self.model


@dataclass(frozen=True)
class Rates:
    """``[rates]``: the lockstep tick is the controller period; every other rate divides it."""

    controller_hz: float = field(100.0, min=1.0, max=2000.0, doc="tick rate (controller, driver)")
    sensors_hz: float = field(100.0, min=0.1, max=2000.0, doc="robot/sensors (Eelume Suite)")
    truth_hz: float = field(100.0, min=0.1, max=2000.0, doc="plant/truth (recorder, analysis)")
    mocap_hz: float = field(100.0, min=0.1, max=2000.0, doc="mocap/pose (Qualisys)")

    def __post_init__(self):
        for name in ("sensors_hz", "truth_hz", "mocap_hz"):
            r = getattr(self, name)
            ratio = self.controller_hz / r
            if r > self.controller_hz or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ConfigError(
                    f"rates.{name}",
                    f"{r:g} Hz must divide the tick rate rates.controller_hz = {self.controller_hz:g} Hz "
                    f"(one sample every whole number of ticks)",
                )

    @property
    def period_s(self) -> float:
        return 1.0 / self.controller_hz


@dataclass(frozen=True)
class Fault:
    """One scheduled fault, at sim time ``at_s`` for ``duration_s`` (0: to the end): ``kill`` (SIGKILL) or
    ``pause`` (SIGSTOP for ``duration_s`` of wall time) a node's process; ``mocap_blackout``;
    ``thruster_failure`` / ``joint_failure`` of actuator ``index`` (0-based); ``thruster_stuck`` at command
    ``value`` (of +-100), ``thruster_reversed``; ``joint_torque_limited`` to +-``value`` Nm;
    ``current_step`` to a water current of ``value`` m/s along inertial x; ``sensor_freeze`` (robot/sensors
    repeat their last sample); ``mocap_outliers`` (every frame displaced by ``value`` m in a seeded random
    direction); ``mocap_frozen`` (the last frame repeated, still marked valid)."""

    kind: str = field("kill", choices=FAULT_KINDS)
    at_s: float = field(0.0, min=0.0)
    duration_s: float = field(0.0, min=0.0)
    node: str = field("", choices=("", *NODES))
    index: int = field(-1, min=-1, max=63)
    value: float = field(0.0, min=-1.0e4, max=1.0e4, doc="the fault's size (its unit depends on kind)")
    on_failure: str = field(
        "stop",
        choices=("stop", "continue"),
        doc="kill/pause: the run stops (failed) or goes on (degraded) when the node fails",
    )
    restart: bool = field(False, doc="kill: start the node again, it rejoins the run (real time)")


@dataclass(frozen=True)
class Faults:
    """``[faults]``: ``[[faults.events]]`` tables, each a `Fault`."""

    events: tuple[Fault, ...] = ()
