"""Every message on the bus: msgspec Structs, their JSON schemas, and the topic registry (DESIGN §8).

This module is the authority for the wire format (docs/ARCHITECTURE.md "Message fields" is the plan it
implements; docs/bus.md is generated from it by ``python -m bus.docgen``).

Conventions: SI units; quaternions [x, y, z, w] (the thesis's p = [epsilon; eta], vector part first); the
configuration/velocity split of (2.3): ``position``/``quaternion`` of the base link centre (inertial frame, z
up), ``v``/``omega`` in the base body frame, ``q``/``qdot`` joint angles/rates; every time is integer
nanoseconds. Arrays are JSON lists of floats. Lengths that hold for every vehicle of the rig are fixed in the
schema (n = 9 links, nq = 8 joints, 14 = 6 + nq generalized coordinates); the number of thrusters m (12 for
the 2020 robot, 7 for 2016) is not, so thruster arrays are unconstrained.

Every Struct is keyword-only; ``header`` is filled by the node runner (seq, stamp_ns, source), so node code
builds messages without it.
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

SCHEMA_VERSION = 1
"""Bumped on any incompatible change of a message; carried in every ``Header.v``."""

N_LINKS = 9
NQ = N_LINKS - 1
N_ZETA = 6 + NQ

Float = float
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
Nanos = Annotated[int, msgspec.Meta(description="nanoseconds")]
Tick = Annotated[int, msgspec.Meta(ge=0, description="lockstep tick (t_k = k * period); in real time the "
                                                     "publisher's own tick counter")]


class Header(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Filled by the runner: ``seq`` per publisher and topic from 0 (+1 per message), ``stamp_ns`` the clock's
    time (sim time in lockstep, CLOCK_MONOTONIC in real time), ``source`` the node name, ``v`` the schema
    version."""

    seq: Annotated[int, msgspec.Meta(ge=0)] = 0
    stamp_ns: Nanos = 0
    source: str = ""
    v: int = SCHEMA_VERSION


def _header() -> Header:
    return Header()


class _Msg(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    header: Header = msgspec.field(default_factory=_header)


class ClockTick(_Msg):
    """``clock``: the plant's sim time per tick (lockstep) or the operator's wall tick (real time)."""

    tick: Tick
    sim_ns: Nanos


class Truth(_Msg):
    """``plant/truth``: the plant's true state at t_k (for the mocap bridge, the recorder and analysis only;
    no controller may subscribe). ``thrust`` and ``joint_torque`` are the actually produced forces [N] and
    applied torques [Nm]; ``link_position``/``link_quaternion`` are the 9 link centres (inertial frame)."""

    tick: Tick
    position: Vec3
    quaternion: Quat
    q: Joints
    v: Vec3
    omega: Vec3
    qdot: Joints
    thrust: PerThruster
    joint_torque: Joints
    link_position: Annotated[list[Vec3], msgspec.Meta(min_length=N_LINKS, max_length=N_LINKS)]
    link_quaternion: Annotated[list[Quat], msgspec.Meta(min_length=N_LINKS, max_length=N_LINKS)]


class RobotSensors(_Msg):
    """``robot/sensors``: what the robot itself reports (Eelume Suite): orientation of the base link and the
    joint angles [rad], sampled at ``sample_ns``."""

    tick: Tick
    sample_ns: Nanos
    quaternion: Quat
    q: Joints


class MocapPose(_Msg):
    """``mocap/pose``: one motion-capture frame of the base link, exposed at ``sample_ns`` (earlier than its
    arrival by the latency); ``valid=false`` with a ``reason`` when the frame was lost (the pose fields then
    carry the last value or zeros and must be ignored)."""

    tick: Tick
    frame: Annotated[int, msgspec.Meta(ge=0)]
    sample_ns: Nanos
    valid: bool
    position: Vec3
    quaternion: Quat
    reason: Literal["", "dropout", "volume", "surface"] = ""


class Desired(_Msg):
    """``controller/desired``: thruster forces [N], joint torques [Nm] and, for position-mode joints (2016),
    joint angle references [rad]."""

    tick: Tick
    thrust: PerThruster
    joint_torque: Joints
    joint_reference: Joints


class ControllerTelemetry(_Msg):
    """``controller/telemetry``: the law's internals per tick: sliding variable ``sigma``, adaptive gains
    ``k1``/``k2`` (empty lists when the law has none), reference (``*_d``) and estimate (``*_hat``), commanded
    generalized force ``tau``, allocation residual ``wrench_error`` (requested - achieved), SRMTP task errors
    (one list per task), and timing: compute time, budget, deadline misses, skipped ticks, the age of each
    input [ns] and the inputs dropped as stale this tick."""

    tick: Tick
    law: str
    observer: str
    sigma: Gen
    k1: list[float]
    k2: list[float]
    position_d: Vec3
    quaternion_d: Quat
    q_d: Joints
    zeta_d: Gen
    position_hat: Vec3
    quaternion_hat: Quat
    q_hat: Joints
    zeta_hat: Gen
    tau: Gen
    wrench_error: Wrench
    task_error: list[list[float]] = msgspec.field(default_factory=list)
    compute_ns: Nanos = 0
    budget_ns: Nanos = 0
    deadline_misses: int = 0
    ticks_skipped: int = 0
    input_age_ns: dict[str, int] = msgspec.field(default_factory=dict)
    stale: list[str] = msgspec.field(default_factory=list)
    mocap_valid: bool = True


class DriverCommand(_Msg):
    """``driver/command``: thruster commands in [-100, 100] (current 0.23 A per unit), joint torques [Nm],
    joint references [rad]; ``watchdog`` is true when the watchdog zeroed thrust; ``desired_age_ns`` is the
    age of the desired command used."""

    tick: Tick
    thruster_command: list[Command]
    joint_torque: Joints
    joint_reference: Joints
    armed: bool
    watchdog: bool
    desired_age_ns: Nanos


EventKind = Literal["arm", "disarm", "start", "stop", "stall", "error", "fault", "info"]


class OpsEvent(_Msg):
    """``ops/events``: lifecycle and operator events. ``node`` is the node concerned (the target of
    arm/disarm, the node that stalled), ``text`` free text (for kind="info" from the runner's shutdown: the
    node's perf counters as a JSON object). kind="start" carries ``start_ns``, the common start instant
    (CLOCK_MONOTONIC ns) every real-time clock counts its deadlines from, and ``nodes``, the names of the
    run's nodes (each node waits until it sees all of them alive before its first tick); ``tick`` is the tick
    the event refers to, if any (an "arm" with a tick applies from that lockstep tick, so a lockstep run stays
    deterministic)."""

    kind: EventKind
    node: str = ""
    text: str = ""
    tick: Annotated[int, msgspec.Meta(ge=0)] = 0
    start_ns: Nanos = 0
    nodes: list[str] = msgspec.field(default_factory=list)


TOPICS: dict[str, type[msgspec.Struct]] = {
    "plant/truth": Truth,
    "robot/sensors": RobotSensors,
    "clock": ClockTick,
    "mocap/pose": MocapPose,
    "controller/desired": Desired,
    "controller/telemetry": ControllerTelemetry,
    "driver/command": DriverCommand,
    "ops/events": OpsEvent,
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
    """The JSON Schema (draft 2020-12) of one message type, self-contained (definitions inlined under $defs).
    """
    schema = msgspec.json.schema(tp)
    schema.setdefault("$schema", "https://json-schema.org/draft/2020-12/schema")
    return schema


def json_schema_bytes(tp: type[msgspec.Struct]) -> bytes:
    """`json_schema` as canonical JSON bytes (sorted keys): what the MCAP recorder stores per channel."""
    return msgspec.json.encode(json_schema(tp), order="sorted")
