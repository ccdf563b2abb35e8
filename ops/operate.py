"""The operator's commands on a live run and a node on its own (issue 12):

    ops estop RUN [--runs DIR]      disarm the driver now: zero thrust and joint torque from its next tick
    ops arm RUN [--runs DIR]        arm it again (after an estop or a latched watchdog trip)
    ops node NAME --run RUN --connect ENDPOINT [--credentials FILE]
                                    run one rig node on its own (another computer), joined to the run's router

``RUN`` is a run directory or a run id under ``--runs``. estop and arm join the run with the ``ops``
credentials of ``RUN/access/ops.json`` and the endpoint of ``RUN/bus.json``, publish the command on
``ops/control`` (copied to ``ops/events``: an event in the log) and wait for the driver's next command to
confirm it. Exit codes: 0 confirmed; 1 not confirmed within ``--timeout-s`` (the command was sent); 2 no
such run, or its credentials cannot be read.

``ops node`` takes the run's resolved scenario ``RUN/scenario.json`` and the node's credentials
``RUN/access/NAME.json`` (or ``--credentials``): copy both from the launcher's host (``scp -p``: keep mode
0600) and start it while ``ops run --without NAME`` waits for it. The node's exit code is its runner's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

NODES = ("plant_emulator", "mocap_bridge", "controller", "thruster_driver")


def add_parsers(sub) -> None:
    for name, what in (("estop", "disarm the driver of a live run now"), ("arm", "re-arm the driver")):
        p = sub.add_parser(name, help=what)
        p.add_argument("run", help="run directory, or run id under --runs")
        p.add_argument("--runs", default="runs", metavar="DIR", help="where `ops run` put it (default: runs)")
        p.add_argument("--timeout-s", type=float, default=5.0, help="wait this long for the confirmation")
    n = sub.add_parser("node", help="run one rig node on its own, joined to a run")
    n.add_argument("name", choices=NODES)
    n.add_argument("--run", required=True, help="the run directory (a copy of it on this host)")
    n.add_argument(
        "--connect", required=True, metavar="ENDPOINT", help="the run's router, e.g. tcp/HOST:7447"
    )
    n.add_argument("--credentials", metavar="FILE", help="default RUN/access/NAME.json")


def _run_dir(run: str, runs: str) -> Path:
    path = Path(run)
    return path if path.is_dir() else Path(runs) / run


def command(args: argparse.Namespace) -> int:
    """`ops estop` / `ops arm` (module docstring)."""
    from bus import keys
    from bus.access import CredentialsError, credentials_path
    from bus.config import from_mapping
    from bus.lifecycle import Control, PassiveSubscriber
    from bus.session import BusConfig

    run_dir = _run_dir(args.run, args.runs)
    bus_file = run_dir / "bus.json"
    if not bus_file.is_file():
        print(f"ops {args.command}: no run at {run_dir} (no bus.json)", file=sys.stderr)
        return 2
    bus = from_mapping(BusConfig, json.loads(bus_file.read_text()), "bus")
    cred = credentials_path(run_dir, "ops")
    if cred.is_file():
        bus = dataclasses.replace(bus, credentials=str(cred))
    run_id = run_dir.name
    kind = "disarm" if args.command == "estop" else "arm"
    text = "emergency stop by the operator (ops estop)" if kind == "disarm" else "re-armed by the operator"
    try:
        ctl = Control(run_id, bus)
    except (CredentialsError, OSError) as exc:
        print(f"ops {args.command}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - zenoh.ZError: the run is not live, or refused us
        print(f"ops {args.command}: cannot join run {run_id}: {exc}", file=sys.stderr)
        return 1
    try:
        sub = PassiveSubscriber(ctl.session, run_id, keys.key(run_id, "driver/command"))
        time.sleep(0.2)  # let the subscription reach the router before the command
        ctl.event(kind, "thruster_driver", text)
        want = kind == "arm"
        end = time.monotonic() + args.timeout_s
        while time.monotonic() < end:
            item = sub.get(0.05)
            if item is not None and json.loads(item[1]).get("armed") is want:
                print(
                    f"ops {args.command}: run {run_id}: driver {'armed' if want else 'disarmed'} "
                    f"(tick {json.loads(item[1])['tick']})"
                )
                return 0
        print(
            f"ops {args.command}: sent, but no {'armed' if want else 'disarmed'} driver command within "
            f"{args.timeout_s:g} s",
            file=sys.stderr,
        )
        return 1
    finally:
        ctl.close()


def node(args: argparse.Namespace) -> int:
    """`ops node NAME --run RUN --connect ENDPOINT` (module docstring)."""
    import importlib

    from bus.access import credentials_path
    from bus.session import ENV_ACCESS_DIR, ENV_CONNECT, ENV_CREDENTIALS, ENV_LISTEN

    run_dir = Path(args.run)
    resolved = run_dir / "scenario.json"
    if not resolved.is_file():
        print(
            f"ops node: no resolved scenario {resolved} (copy the run directory from the launcher's host)",
            file=sys.stderr,
        )
        return 2
    cred = Path(args.credentials) if args.credentials else credentials_path(run_dir, args.name)
    if not cred.is_file():
        print(
            f"ops node: no credentials {cred} (copy RUN/access/{args.name}.json, mode 0600)", file=sys.stderr
        )
        return 2
    for var in (ENV_LISTEN, ENV_ACCESS_DIR):
        os.environ.pop(var, None)
    os.environ[ENV_CONNECT] = args.connect
    os.environ[ENV_CREDENTIALS] = str(cred)
    main = importlib.import_module(f"{args.name}.node").main
    return int(main(["--scenario", str(resolved), "--run-id", run_dir.name]) or 0)


COMMANDS = {"estop": command, "arm": command, "node": node}
