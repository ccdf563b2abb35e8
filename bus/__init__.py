"""The bus: message types, codec, keys, Zenoh session config, clocks, node runner.

Importing `bus` (or `bus.messages`, `bus.codec`, `bus.keys`, `bus.clock`) does not import Zenoh;
`bus.session`, `bus.node` and `bus.lifecycle` do, and their names are loaded here on first use.
"""

from bus.clock import Clock, LockstepClock, RealTimeClock
from bus.codec import DecodeError, EncodeError, decode, encode
from bus.config import ConfigError
from bus.keys import alive_key, key, run_prefix
from bus.messages import (
    SCHEMA_VERSION,
    TOPICS,
    ClockTick,
    ControllerTelemetry,
    Desired,
    DriverCommand,
    Header,
    MocapPose,
    OpsEvent,
    RobotSensors,
    Truth,
    json_schema,
)

_LAZY = {
    "BusConfig": "bus.session",
    "open_session": "bus.session",
    "Inputs": "bus.node",
    "Received": "bus.node",
    "Runner": "bus.node",
    "run_node": "bus.node",
    "PassiveSubscriber": "bus.node",
    "Control": "bus.lifecycle",
    "wait_for_nodes": "bus.lifecycle",
    "start_run": "bus.lifecycle",
    "stop_run": "bus.lifecycle",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bus' has no attribute {name!r}")


__all__ = [
    "SCHEMA_VERSION",
    "TOPICS",
    "Clock",
    "ClockTick",
    "ConfigError",
    "ControllerTelemetry",
    "DecodeError",
    "Desired",
    "DriverCommand",
    "EncodeError",
    "Header",
    "LockstepClock",
    "MocapPose",
    "OpsEvent",
    "RealTimeClock",
    "RobotSensors",
    "Truth",
    "alive_key",
    "decode",
    "encode",
    "json_schema",
    "key",
    "run_prefix",
    *_LAZY,
]
