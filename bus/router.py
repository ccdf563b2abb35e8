"""The run's Zenoh router with access control (bus.access): ``python -m bus.router --run-id ID --access-dir
DIR --listen ENDPOINT [--listen ...] [--no-low-latency]``.

It listens on the run's endpoint(s), authenticates every link (``transport.auth.usrpwd``, the dictionary
``DIR/users.txt``) and filters every message on ingress by the rules of `bus.access.acl` (default deny). It
prints one line ``router listening on ...`` once its session is open and runs until SIGTERM/SIGINT.

Zenoh's log goes to stderr (``ops run``: ``RUN/logs/router.log``) at level ``warn`` plus ``debug`` for link
establishment, where Zenoh reports a refused authentication ("UsrPwd extension - Recv InitSyn. Expected
extension.", "... Invalid user.", "... Invalid password."). Zenoh reports a message denied by access control
only at ``trace`` (with a line for every allowed one too): ``AIAUV_ZENOH_LOG=trace-acl`` adds that (a
diagnostic, it costs a log line per message); ``RUST_LOG`` replaces the whole filter.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from pathlib import Path

import zenoh

from bus import keys
from bus.access import DICTIONARY, PUBLISHES, acl
from bus.session import BusConfig

LOG_FILTER = "warn,zenoh_transport::unicast::establishment::accept=debug"
ACL_TRACE = ",zenoh::net::routing::interceptor::access_control=trace"


def router_config(run_id: str, bus: BusConfig, access_dir: str | Path) -> zenoh.Config:
    """The zenoh.Config of the run's router: `bus`'s listen endpoints and transport, gossip and multicast off,
    the dictionary of `access_dir`, the access-control rules of `bus.access.acl`."""
    dictionary = Path(access_dir) / DICTIONARY
    if not dictionary.is_file():
        raise FileNotFoundError(f"router: no user-password dictionary {dictionary}")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    if bus.low_latency:
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(bus.listen)))
    cfg.insert_json5("connect/endpoints", "[]")
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(dictionary)))
    cfg.insert_json5("access_control", json.dumps(acl(run_id, PUBLISHES)))
    return cfg


def open_router(run_id: str, bus: BusConfig, access_dir: str | Path) -> zenoh.Session:
    return zenoh.open(router_config(run_id, bus, access_dir))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bus.router", description=__doc__.splitlines()[0])
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--access-dir", required=True, help="the run's access/ directory (users.txt)")
    ap.add_argument("--listen", action="append", required=True, help="endpoint (repeatable)")
    ap.add_argument(
        "--no-low-latency", action="store_true", help="Zenoh's default transport (bus.low_latency)"
    )
    args = ap.parse_args(argv)
    keys.check_run_id(args.run_id)
    log = os.environ.get("AIAUV_ZENOH_LOG", "")
    zenoh.init_log_from_env_or(LOG_FILTER + (ACL_TRACE if log == "trace-acl" else ""))
    bus = BusConfig(mode="router", listen=tuple(args.listen), low_latency=not args.no_low_latency)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *a: stop.set())
    try:
        session = open_router(args.run_id, bus, args.access_dir)
    except (OSError, zenoh.ZError) as exc:
        print(f"router: cannot open: {exc}", file=sys.stderr, flush=True)
        return 1
    print(f"router listening on {', '.join(bus.listen)} (run {args.run_id}, access control on)", flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
