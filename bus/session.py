"""Zenoh session configuration: peer mode, multicast scouting off, explicit endpoints.

`BusConfig` is the scenario's ``[bus]`` section. Defaults keep everything on 127.0.0.1; every endpoint can be
overridden by the scenario or, last and strongest, by the environment (so one process can be moved to another
host without editing the scenario):

- ``AIAUV_ZENOH_LISTEN``  comma-separated listen endpoints, e.g. ``tcp/0.0.0.0:7447``
- ``AIAUV_ZENOH_CONNECT`` comma-separated connect endpoints, e.g. ``tcp/10.0.0.2:7447``

How the processes of a run find each other (measured, see docs/bus.md "Discovery"): the launcher listens on
one free port; every node connects to it and listens on ``tcp/127.0.0.1:0``; Zenoh's gossip then gives a
direct peer-to-peer mesh, which keeps working when the launcher's session is gone (of each pair, the peer with
the greater Zenoh id opens the link: ``autoconnect_strategy`` "greater-zid").

Transport (``low_latency``, default on; docs/bus.md "Transport"): Zenoh's lowlatency unicast mode writes a put
to the socket on the publishing thread instead of handing it to a transmission task, which halves a hop of the
lockstep chain (≈ 220 → ≈ 110 µs, docs/benchmarks.md). It has no QoS priorities and no fragmentation (every
message of the rig is ≈ 1.3 kB, a batch is 64 kB), and a peer in this mode cannot talk to one that is not: a
third-party tool joining a run takes the run's ``[bus]`` section (``RUN/bus.json``) or sets the same two keys.
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import zenoh

from bus.config import ConfigError, field, from_mapping

ENV_LISTEN = "AIAUV_ZENOH_LISTEN"
ENV_CONNECT = "AIAUV_ZENOH_CONNECT"
ENV_CREDENTIALS = "AIAUV_ZENOH_CREDENTIALS"
"""The credentials file (``{"user", "password"}``, bus.access) of this one process (``ops node``)."""
ENV_ACCESS_DIR = "AIAUV_ZENOH_ACCESS_DIR"
"""A run's ``access/`` directory: each process takes ``<its name>.json`` from it (set by ``ops run``)."""
_PROTOCOLS = ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws")
PHASE_S = {"plant_emulator": 0.0, "mocap_bridge": 0.001, "controller": 0.002, "thruster_driver": 0.004}
"""Default real-time phases of the rig's nodes (docs/bus.md "Real time"): the plant steps and publishes at the
start of the period, the bridge follows, the controller has the period's sensors, the driver the period's
desired command, and the plant's next step the period's command: sensing -> actuation in one period."""


def _check_endpoint(endpoint: str, key: str) -> str:
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in _PROTOCOLS or not rest:
        known = ", ".join(_PROTOCOLS)
        raise ConfigError(key, f"endpoint {endpoint!r} is not '<protocol>/<address>' ({known})")
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        host, colon, port = rest.split("#")[0].rpartition(":")
        if not colon or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ConfigError(key, f"endpoint {endpoint!r} needs '<host>:<port>' (port 0..65535)")
    return endpoint


@dataclass(frozen=True)
class BusConfig:
    """How a process joins the bus. Loaded from the scenario's ``[bus]`` section with `from_mapping`."""

    listen: tuple[str, ...] = field(("tcp/127.0.0.1:0",), doc="endpoints this process listens on")
    connect: tuple[str, ...] = field((), doc="endpoints this process connects to (the launcher's listener)")
    mode: str = field("peer", choices=("peer", "client"), doc="Zenoh mode (the run's router: bus.router)")
    multicast_scouting: bool = field(False, doc="multicast discovery (off: the lab network is not ours)")
    gossip: bool = field(True, doc="gossip scouting: peers learn each other through the first connection")
    low_latency: bool = field(
        True,
        doc="Zenoh's lowlatency unicast transport (QoS off): a put is written to the socket on the caller's "
        "thread, no transmission queue; every process of a run must agree",
    )
    access_control: bool = field(
        True,
        doc="ops run: Zenoh access control and user-password authentication (bus.access): a router per run, "
        "every process its client with its own credentials; false: the unauthenticated peer mesh",
    )
    credentials: str = field(
        "",
        doc="this process's credentials file (bus.access; set by the launcher, not in a scenario): "
        "given, the process is a client of the run's router and listens on nothing",
    )
    clock_offset_bound_s: float = field(
        0.001,
        min=0.0,
        max=1.0,
        doc="real time: the largest clock offset of a node to the launcher (measured over the bus at start, "
        "bus.clock.estimate_offset) a run starts with; the hosts keep CLOCK_REALTIME in sync "
        "(chrony, PTP)",
    )
    lockstep_timeout_s: float = field(10.0, min=0.01, doc="wall time a lockstep node waits for a gate")
    start_timeout_s: float = field(30.0, min=0.01, doc="wall time a node waits for the start event")
    realtime_priority: int = field(
        10,
        min=0,
        max=99,
        doc="real time: SCHED_FIFO priority of each node process (0: the ordinary time-sharing scheduler)",
    )
    lockstep_priority: int = field(
        10,
        min=0,
        max=99,
        doc="lockstep: SCHED_FIFO priority of each node process (0: the ordinary time-sharing scheduler)",
    )
    cpu_latency_us: int = field(
        0,
        min=-1,
        max=2_000_000,
        doc="PM QoS CPU wake-up latency each node requests while it runs (/dev/cpu_dma_latency, Linux, "
        "root): 0 keeps idle CPUs polling, not halting, between ticks; -1: no request",
    )
    phase_s: dict[str, float] = field(
        dict(PHASE_S),
        min=0.0,
        doc="real time: per node name, the offset of its deadlines within its period (start + k T + phase); "
        "other nodes 0",
    )

    def __post_init__(self):
        for name in ("listen", "connect"):
            for i, ep in enumerate(getattr(self, name)):
                if not isinstance(ep, str):
                    raise ConfigError(f"bus.{name}[{i}]", f"expected a string, got {ep!r}")
                _check_endpoint(ep, f"bus.{name}[{i}]")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, prefix: str = "bus") -> BusConfig:
        """The ``[bus]`` section (None or {} gives the defaults); ConfigError naming ``bus.<key>``. A
        ``phase_s`` table is merged over the default phases (name only the nodes you move)."""
        data = dict(data or {})
        if isinstance(data.get("phase_s"), Mapping):
            data["phase_s"] = {**PHASE_S, **data["phase_s"]}
        return from_mapping(cls, data, prefix)

    from_dict = from_mapping

    def with_env(self, env: Mapping[str, str] | None = None) -> BusConfig:
        """This config with ``AIAUV_ZENOH_LISTEN`` / ``AIAUV_ZENOH_CONNECT`` applied (when set and non-empty)."""
        env = os.environ if env is None else env
        changes: dict[str, Any] = {}
        for var, name in ((ENV_LISTEN, "listen"), (ENV_CONNECT, "connect")):
            value = env.get(var, "").strip()
            if value:
                eps = tuple(e.strip() for e in value.split(",") if e.strip())
                for i, ep in enumerate(eps):
                    _check_endpoint(ep, f"{var}[{i}]")
                changes[name] = eps
        value = env.get(ENV_CREDENTIALS, "").strip()
        if value:
            changes["credentials"] = value
        return replace(self, **changes) if changes else self

    def for_process(self, name: str, env: Mapping[str, str] | None = None) -> BusConfig:
        """This config with the credentials of process `name` (``AIAUV_ZENOH_ACCESS_DIR/<name>.json``) when
        none is set and the launcher gave an access directory."""
        env = os.environ if env is None else env
        folder = env.get(ENV_ACCESS_DIR, "").strip()
        if self.credentials or not folder or not name:
            return self
        return replace(self, credentials=os.path.join(folder, f"{name}.json"))

    def zenoh_config(self) -> zenoh.Config:
        """The zenoh.Config of this BusConfig (with `credentials`: a client that presents them, no listener;
        bus.access.CredentialsError naming the file when they cannot be read)."""
        cfg = zenoh.Config()
        if self.credentials:
            from bus.access import Credentials

            cred = Credentials.load(self.credentials)
            cfg.insert_json5("mode", '"client"')
            cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(cred.user))
            cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(cred.password))
            cfg.insert_json5("scouting/multicast/enabled", "false")
            if self.low_latency:
                cfg.insert_json5("transport/unicast/lowlatency", "true")
                cfg.insert_json5("transport/unicast/qos/enabled", "false")
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
            return cfg
        cfg.insert_json5("mode", json.dumps(self.mode))
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        cfg.insert_json5("scouting/gossip/enabled", json.dumps(self.gossip))
        # Of two peers that learn of each other by gossip only the one with the greater Zenoh id connects: no
        # simultaneous open (with the lowlatency transport two crossing opens could leave a pair unlinked).
        cfg.insert_json5("scouting/gossip/autoconnect_strategy", '{"peer": {"to_peer": "greater-zid"}}')
        if self.low_latency:
            cfg.insert_json5("transport/unicast/lowlatency", "true")
            cfg.insert_json5("transport/unicast/qos/enabled", "false")
        if self.mode == "peer" or self.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        return cfg


def env_report(section: Mapping[str, Any] | None, env: Mapping[str, str] | None = None) -> str:
    """'' or one line naming the bus settings this process takes from the environment over the scenario's
    ``[bus]`` `section`, so that an override is reported, not silent: under ``ops run`` (which sets
    ``AIAUV_ZENOH_ACCESS_DIR``) the endpoints that replace ones the scenario names; a process started on its
    own (``ops node``) every setting it takes from the environment."""
    env = os.environ if env is None else env
    section = section or {}
    by_launcher = bool(env.get(ENV_ACCESS_DIR, "").strip())
    got = []
    for var, key in ((ENV_LISTEN, "listen"), (ENV_CONNECT, "connect"), (ENV_CREDENTIALS, "credentials")):
        value = env.get(var, "").strip()
        if value and (not by_launcher or key in section and str(section[key]) != value):
            got.append(
                f"{var}={value}"
                + (f" (the scenario's bus.{key}: {section[key]!r})" if key in section else "")
            )
    return f"bus settings from the environment over the scenario's [bus]: {', '.join(got)}" if got else ""


def resolve(section: Mapping[str, Any] | None = None, env: Mapping[str, str] | None = None) -> BusConfig:
    """The effective BusConfig of a process: scenario ``[bus]`` section, then the environment."""
    return BusConfig.from_mapping(section).with_env(env)


def open_session(config: BusConfig | None = None, name: str = "") -> zenoh.Session:
    """A Zenoh session for `config` (defaults + environment when None) of process `name` (its credentials:
    `BusConfig.for_process`). Close it explicitly (or use `with`)."""
    config = (resolve() if config is None else config).for_process(name)
    return zenoh.open(config.zenoh_config())


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on `host` right now (for the launcher's listener)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def launcher_configs(
    port: int | None = None, host: str = "127.0.0.1", base: BusConfig | None = None
) -> tuple[BusConfig, BusConfig]:
    """(launcher's config, every node's config) for one run on `host`: the launcher listens on `port` (a free
    one when None); nodes connect to it and listen on an ephemeral port of `host`."""
    base = base or BusConfig()
    port = free_port(host) if port is None else port
    hub = f"tcp/{host}:{port}"
    return replace(base, listen=(hub,), connect=()), replace(base, listen=(f"tcp/{host}:0",), connect=(hub,))


def access_configs(
    port: int | None = None, host: str = "127.0.0.1", base: BusConfig | None = None
) -> tuple[BusConfig, BusConfig]:
    """(the router's config, every client's config) of a run with access control (bus.access): the router
    listens on the scenario's ``bus.listen`` when it names a fixed port (another host's nodes connect there),
    else on `port` of `host` (a free one when None); clients connect to it and listen on nothing."""
    base = base or BusConfig()
    fixed = [ep for ep in base.listen if not ep.endswith(":0")]
    if fixed and base.listen != BusConfig().listen:
        listen = tuple(fixed)
        proto, _, rest = fixed[0].partition("/")
        h, _, p = rest.rpartition(":")
        local = "127.0.0.1" if h in ("0.0.0.0", "[::]", "") else h
        hub = f"{proto}/{local}:{p}"
    else:
        port = free_port(host) if port is None else port
        hub = f"tcp/{host}:{port}"
        listen = (hub,)
    return (
        replace(base, mode="router", listen=listen, connect=(), credentials=""),
        replace(base, mode="client", listen=(), connect=(hub,), credentials=""),
    )


def env_for(config: BusConfig, access_dir: str = "") -> dict[str, str]:
    """Environment variables that make a child process use `config`'s endpoints (and, given `access_dir`,
    the credentials of its own name from there)."""
    env = {ENV_LISTEN: ",".join(config.listen), ENV_CONNECT: ",".join(config.connect)}
    if access_dir:
        env[ENV_ACCESS_DIR] = str(access_dir)
    return env
