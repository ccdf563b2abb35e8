"""Every message on the bus: msgspec Structs, their JSON schemas, and the topic registry.

This module is the authority for the wire format (docs/ARCHITECTURE.md "Message fields" is the plan it
implements; docs/bus.md is generated from it by ``python -m bus.docgen``).

Conventions: SI units; quaternions [x, y, z, w] (the thesis's p = [epsilon; eta], vector part first); the
configuration/velocity split of (2.3): ``position``/``quaternion`` of the base link centre (inertial frame, z
up), ``v``/``omega`` in the base body frame, ``q``/``qdot`` joint angles/rates; every time is integer
nanoseconds. Arrays are JSON lists of floats. Lengths that hold for every vehicle of the rig are fixed in the
schema (n = 9 links, nq = 8 joints, 14 = 6 + nq generalized coordinates); the number of thrusters m (12 for
the 2020 robot, 7 for 2016) is not, so thruster arrays are unconstrained.

Every Struct is keyword-only (construct with field names; on the wire ``header`` comes first). ``header`` is
filled by the node runner (seq, stamp_ns, source), so node code builds messages without it.
"""

from typing import Annotated, Literal

import msgspec

SCHEMA_VERSION = 1
"""Bumped on any incompatible change of a message; carried in every ``Header.v``."""

N_LINKS = 9
NQ = N_LINKS - 1
N_ZETA = 6 + NQ

Vec3 = Annotated[list[float], msgspec.Meta(min_length=3, max_length=3, description="[x, y, z]")]
Quat = Annotated[
    list[float], msgspec.Meta(min_length=4, max_length=4, description="unit quaternion [x, y, z, w]")
]
Joints = Annotated[
    list[float], msgspec.Meta(min_length=NQ, max_length=NQ, description="one per joint (nq = 8)")
]
Gen = Annotated[
    list[float],
    msgspec.Meta(min_length=N_ZETA, max_length=N_ZETA, description="generalized [v, omega, qdot] (14)"),
]
Wrench = Annotated[list[float], msgspec.Meta(min_length=6, max_length=6, description="[force; moment]")]
PerThruster = Annotated[list[float], msgspec.Meta(description="one per thruster (m = 12 or 7)")]
Command = Annotated[float, msgspec.Meta(ge=-100.0, le=100.0)]
Tick = Annotated[
    int,
    msgspec.Meta(
        ge=0, description="lockstep tick k (t_k = k * period); in real time the publisher's own tick counter"
    ),
]


def D(tp, text: str):
    """`tp` with a description in its JSON schema (units in brackets)."""
    return Annotated[tp, msgspec.Meta(description=text)]


class Header(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Filled by the runner: ``seq`` per publisher and topic from 0 (+1 per message), ``stamp_ns`` the clock's
    time (sim time in lockstep, the time base bus.clock.base_ns in real time), ``source`` the node name, ``v``
    the schema
    version."""

    seq: D(Annotated[int, msgspec.Meta(ge=0)], "per publisher and topic, from 0, +1 per message") = 0
    stamp_ns: D(
        int, "[ns] sim time (lockstep) or the time base bus.clock.base_ns (real time) at publication"
    ) = 0
    source: D(str, "name of the publishing node") = ""
    v: D(int, "schema version (SCHEMA_VERSION)") = SCHEMA_VERSION


def _header() -> Header:
    return Header()


class _Msg(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    header: Header = msgspec.field(default_factory=_header)


class ClockTick(_Msg, kw_only=True):
    """``clock``: the plant's sim time per tick (lockstep) or the operator's wall tick (real time)."""

    tick: Tick
    sim_ns: D(int, "[ns] sim time of the tick, tick * period")


class Truth(_Msg, kw_only=True):
    """``plant/truth``: the plant's true state at t_k (for the mocap bridge, the recorder and analysis only;
    no controller may subscribe). ``thrust`` and ``joint_torque`` are the actually produced forces [N] and
    applied torques [Nm]; ``link_position``/``link_quaternion`` are the 9 link centres (inertial frame)."""

    tick: Tick
    position: D(Vec3, "[m] base link centre, inertial frame (z up, surface z = 0)")
    quaternion: D(Quat, "base link orientation, body -> inertial, [x, y, z, w]")
    q: D(Joints, "[rad] joint angles q_1..q_8")
    v: D(Vec3, "[m/s] base linear velocity, base body frame")
    omega: D(Vec3, "[rad/s] base angular velocity, base body frame")
    qdot: D(Joints, "[rad/s] joint rates")
    thrust: D(PerThruster, "[N] thrust actually produced, per thruster")
    joint_torque: D(Joints, "[Nm] joint torque actually applied")
    link_position: D(
        Annotated[list[Vec3], msgspec.Meta(min_length=N_LINKS, max_length=N_LINKS)],
        "[m] centres of links 1..9, inertial frame",
    )
    link_quaternion: D(
        Annotated[list[Quat], msgspec.Meta(min_length=N_LINKS, max_length=N_LINKS)],
        "orientations of links 1..9, body -> inertial, [x, y, z, w]",
    )


class RobotSensors(_Msg, kw_only=True):
    """``robot/sensors``: what the robot itself reports (Eelume Suite): orientation of the base link and the
    joint angles [rad], sampled at ``sample_ns``."""

    tick: Tick
    sample_ns: D(int, "[ns] sampling instant (sim time in lockstep)")
    quaternion: D(Quat, "base link orientation, body -> inertial, [x, y, z, w]")
    q: D(Joints, "[rad] joint angles q_1..q_8")


class MocapPose(_Msg, kw_only=True):
    """``mocap/pose``: one motion-capture frame of the base link, exposed at ``sample_ns`` (earlier than its
    arrival by the latency); ``valid=false`` with a ``reason`` when the frame was lost (the pose fields then
    carry the last value or zeros and must be ignored)."""

    tick: Tick
    frame: D(Annotated[int, msgspec.Meta(ge=0)], "mocap frame counter")
    sample_ns: D(int, "[ns] exposure instant of the frame")
    valid: D(bool, "false when the frame was lost: ignore the pose")
    position: D(Vec3, "[m] base link centre, inertial frame")
    quaternion: D(Quat, "base link orientation, body -> inertial, [x, y, z, w]")
    reason: D(Literal["", "dropout", "volume", "surface"], 'why the frame is invalid ("" when valid)') = ""


class Desired(_Msg, kw_only=True):
    """``controller/desired``: thruster forces [N], joint torques [Nm] and, for position-mode joints (2016),
    joint angle references [rad]."""

    tick: Tick
    thrust: D(PerThruster, "[N] desired thrust per thruster")
    joint_torque: D(Joints, "[Nm] desired joint torques")
    joint_reference: D(Joints, "[rad] joint angle references (position-mode joints, 2016)")


class ControllerTelemetry(_Msg, kw_only=True):
    """``controller/telemetry``: the law's internals per tick: sliding variable ``sigma``, adaptive gains
    ``k1``/``k2`` (empty lists when the law has none), reference (``*_d``) and estimate (``*_hat``), commanded
    generalized force ``tau``, allocation residual ``wrench_error`` (requested - achieved), SRMTP task errors
    (one list per task), and timing: compute time, budget, deadline misses, skipped ticks, the age of each
    input [ns] and the inputs dropped as stale this tick."""

    tick: Tick
    law: D(str, "control law name")
    observer: D(str, "observer name (ekf, hosmo, truth-velocity)")
    sigma: D(Gen, "sliding variable (14)")
    k1: D(list[float], "adaptive gains k1 (14), empty when the law has none")
    k2: D(list[float], "adaptive gains k2 (14), empty when the law has none")
    position_d: D(Vec3, "[m] reference base position, inertial")
    quaternion_d: D(Quat, "reference base orientation [x, y, z, w]")
    q_d: D(Joints, "[rad] reference joint angles")
    zeta_d: D(Gen, "reference velocity [v (m/s); omega (rad/s); qdot (rad/s)], body frame")
    position_hat: D(Vec3, "[m] estimated base position, inertial")
    quaternion_hat: D(Quat, "estimated base orientation [x, y, z, w]")
    q_hat: D(Joints, "[rad] estimated joint angles")
    zeta_hat: D(Gen, "estimated velocity [v; omega; qdot], body frame")
    tau: D(Gen, "commanded generalized force [force (N); moment (Nm); joint torques (Nm)]")
    wrench_error: D(Wrench, "allocation residual, requested - achieved base wrench [N; Nm]")
    task_error: D(list[list[float]], "SRMTP task errors, one list per task") = msgspec.field(
        default_factory=list
    )
    compute_ns: D(
        int,
        "[ns] compute time of this tick: on_tick, plus its estimation and reference done "
        "ahead in the previous tick's after_tick",
    ) = 0
    budget_ns: D(int, "[ns] per-tick time budget") = 0
    deadline_misses: D(int, "deadline misses so far") = 0
    ticks_skipped: D(int, "ticks skipped so far") = 0
    input_age_ns: D(dict[str, int], "[ns] age of each input (topic suffix -> age)") = msgspec.field(
        default_factory=dict
    )
    stale: D(list[str], "inputs dropped as stale this tick (topic suffixes)") = msgspec.field(
        default_factory=list
    )
    mocap_valid: D(bool, "the mocap frame used this tick was valid") = True


class DriverCommand(_Msg, kw_only=True):
    """``driver/command``: thruster commands in [-100, 100] (current 0.23 A per unit), joint torques [Nm],
    joint references [rad]; ``watchdog`` is true when the watchdog zeroed thrust; ``desired_age_ns`` is the
    age of the desired command used."""

    tick: Tick
    thruster_command: D(list[Command], "per thruster, in [-100, 100]; motor current = 0.23 A * command")
    joint_torque: D(Joints, "[Nm] joint torque commands, limited")
    joint_reference: D(Joints, "[rad] joint angle references (position-mode joints, 2016)")
    armed: D(bool, "false: thrust and torque are zero")
    watchdog: D(bool, "true when the watchdog zeroed thrust (desired command too old)")
    desired_age_ns: D(int, "[ns] age of the desired command used")


EventKind = Literal["arm", "disarm", "start", "stop", "stall", "error", "fault", "info", "probe"]


class OpsEvent(_Msg, kw_only=True):
    """``ops/events``: lifecycle and operator events (the run's event log, put by ops and the rig nodes);
    ``ops/control``: the commands among them (kinds start, stop, arm, disarm, fault), put by ops alone (access
    control, bus.access) and the only ones a node obeys; ops copies each to ``ops/events`` for the log. ``node`` is the node concerned (the target of
    arm/disarm, the node that stalled), ``text`` free text (for kind="info" from the runner's shutdown: the
    node's perf counters as a JSON object). kind="start" carries ``start_ns``, the common start instant
    (bus.clock.base_ns) every real-time clock counts its deadlines from, and ``nodes``, the names of the
    run's nodes (each node waits until it sees all of them alive before its first tick); ``tick`` is the tick
    the event refers to, if any (an "arm" with a tick applies from that lockstep tick, so a lockstep run stays
    deterministic)."""

    kind: D(EventKind, "event kind")
    node: D(str, 'node concerned ("" = every node / none)') = ""
    text: D(str, "free text; kind=info from a runner: its perf counters as JSON") = ""
    tick: D(Annotated[int, msgspec.Meta(ge=0)], "tick the event refers to / applies from") = 0
    start_ns: D(
        int,
        "[ns] kind=start: common start instant (bus.clock.base_ns); kind=probe: the probe's send "
        "instant, echoed by the answer",
    ) = 0
    nodes: D(list[str], "kind=start: names of every node of the run") = msgspec.field(default_factory=list)


TOPICS: dict[str, type[msgspec.Struct]] = {
    "plant/truth": Truth,
    "robot/sensors": RobotSensors,
    "clock": ClockTick,
    "mocap/pose": MocapPose,
    "controller/desired": Desired,
    "controller/telemetry": ControllerTelemetry,
    "driver/command": DriverCommand,
    "ops/events": OpsEvent,
    "ops/control": OpsEvent,
}
"""Key suffix (``aiauv/<run>/<suffix>``) -> message type."""

MESSAGE_TYPES: tuple[type[msgspec.Struct], ...] = (Header, *dict.fromkeys(TOPICS.values()))


def type_for(suffix: str) -> type[msgspec.Struct]:
    """The message type of a key suffix; ValueError naming the suffix when it is not a topic of the rig."""
    try:
        return TOPICS[suffix]
    except KeyError:
        raise ValueError(f"unknown topic {suffix!r} (known: {', '.join(TOPICS)})") from None


def json_schema(tp: type[msgspec.Struct]) -> dict:
    """The JSON Schema (draft 2020-12) of one message type, self-contained (definitions inlined under $defs)."""
    schema = msgspec.json.schema(tp)
    schema.setdefault("$schema", "https://json-schema.org/draft/2020-12/schema")
    return schema


def json_schema_bytes(tp: type[msgspec.Struct]) -> bytes:
    """`json_schema` as canonical JSON bytes (sorted keys): what the MCAP recorder stores per channel."""
    return msgspec.json.encode(json_schema(tp), order="sorted")
