"""The ``ops`` command (console script; also ``python -m ops``): what the operator touches (issue 5).

    ops run [SCENARIO] [--controller LAW] [--preset NAME] [--observer ekf|hosmo|truth-velocity]
            [--profile ideal|lab] [--mode lockstep|realtime] [--duration S] [--seed N] [--out DIR]
            [--rerun spawn|connect [URL]|save [FILE.rrd]|off] [--set SECTION.KEY=VALUE ...] [--no-report]
    ops scenarios                 one line per scenario file
    ops check SCENARIO            validate; print the resolved summary or the error naming the key (exit 2)
    ops analyze RUN... [--thesis TABLE]      (ops.analysis)
    ops monitor RUN_ID [--rerun ...]         attach Rerun to a live run (ops.monitor)
    ops replay FILE.mcap [--rerun ...]       send a finished log to Rerun (ops.monitor)
    ops estop RUN / ops arm RUN              disarm / re-arm the driver of a live run (ops.operate)
    ops node NAME --run RUN --connect EP     one rig node on its own, e.g. on another computer (ops.operate)

Exit codes: 0 success; 1 the run failed (the reason and the node are printed and in RUN/status.json);
2 a bad scenario or bad arguments (nothing was started); 130 interrupted (Ctrl-C; the log is kept).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Any

from bus.config import ConfigError

OBSERVER_NAMES = {"truth-velocity": "truth"}
"""`--observer` spelling (the issue's) -> the controller's `observer` value."""


def _value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (``0.5``, ``true``, ``"lab"``, ``[1, 2]``), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def overrides_from(args: argparse.Namespace) -> dict[str, Any]:
    """The ``{"section.key": value}`` overrides of `ops run`'s options (see ops.scenario.CLI_OVERRIDES)."""
    from ops.scenario import CLI_OVERRIDES

    out: dict[str, Any] = {}
    for option, dotted in CLI_OVERRIDES.items():
        value = getattr(args, option, None)
        if value is not None:
            out[dotted] = OBSERVER_NAMES.get(value, value) if option == "observer" else value
    if getattr(args, "profile", None) is not None:
        out["mocap.profile"] = args.profile  # the lab's Qualisys goes with the lab's plant
    for item in getattr(args, "set", None) or []:
        key, sep, text = item.partition("=")
        if not sep or "." not in key:
            raise ConfigError(item, "--set takes SECTION.KEY=VALUE")
        out[key.strip()] = _value(text.strip())
    return out


def _rerun(values: list[str] | None) -> tuple[str, str]:
    """(mode, target) from ``--rerun spawn | connect URL | save [FILE] | off``."""
    if not values:
        return "off", ""
    mode, rest = values[0], values[1:]
    if mode not in ("spawn", "connect", "save", "off"):
        raise ConfigError("--rerun", f"must be spawn, connect [URL], save [FILE.rrd] or off, got {mode!r}")
    if mode == "connect" and len(rest) > 1:
        raise ConfigError("--rerun", "connect takes one URL (default: the local viewer)")
    if mode in ("spawn", "off") and rest or mode == "save" and len(rest) > 1:
        raise ConfigError("--rerun", f"unexpected {' '.join(rest)!r} after {mode!r}")
    return mode, rest[0] if rest else ""


def cmd_run(args: argparse.Namespace) -> int:
    from ops import launcher, scenario

    try:
        sc = scenario.load(args.scenario, overrides_from(args))
        rerun, target = _rerun(args.rerun)
    except ConfigError as exc:
        print(f"ops run: {exc}", file=sys.stderr)
        return 2
    if sc.unchecked:
        why = "; ".join(f"[{k}] {v}" for k, v in sc.unchecked.items())
        print(f"ops run: cannot run {sc.name}: sections not validated: {why}", file=sys.stderr)
        return 2
    print(sc.summary(), file=sys.stderr)
    outcome, run_dir = launcher.run_scenario(
        sc, Path(args.out), rerun=rerun, rerun_target=target, progress=not args.quiet,
        without=tuple(args.without),
    )
    mcap = run_dir / launcher.MCAP_NAME
    if not args.no_report and mcap.exists():
        try:
            from ops import analysis

            analysis.analyze(run_dir, report=True)
            print(f"report: {run_dir / 'report'}  metrics: {run_dir / 'metrics.json'}", file=sys.stderr)
        except Exception as exc:  # noqa: BLE001 - a failed analysis must not hide the run's own outcome
            print(f"ops run: analysis failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    verdict = "completed" if outcome.ok else ("INTERRUPTED" if outcome.interrupted else "FAILED")
    print(
        f"run {run_dir.name}: {verdict}: {outcome.reason} (sim {outcome.sim_time_s:.2f} s, "
        f"wall {outcome.wall_time_s:.1f} s)",
        file=sys.stderr,
    )
    print(run_dir)
    return outcome.exit_code


def cmd_scenarios(args: argparse.Namespace) -> int:
    from ops import scenario

    rows = scenario.list_scenarios()
    width = max((len(r[0]) for r in rows), default=10)
    for name, info, description in rows:
        mark = "*" if name == scenario.DEFAULT_SCENARIO else " "
        print(f"{mark}{name:<{width}}  {info}  {description}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from ops import scenario

    try:
        sc = scenario.load(args.scenario, overrides_from(args))
    except ConfigError as exc:
        print(f"ops check: {exc}", file=sys.stderr)
        return 2
    print(sc.summary())
    if sc.unchecked:
        print("ops check: some sections could not be validated here (see UNCHECKED)", file=sys.stderr)
        return 2
    print("ok")
    return 0


def _sink(values: list[str] | None) -> dict[str, Any]:
    """ops.monitor's sink arguments; none given: the monitor's default (a viewer, or an .rrd headless)."""
    if not values:
        return {"sink": None}
    mode, target = _rerun(values)
    if mode == "off":
        raise ConfigError("--rerun", "'off' makes no sense here")
    return {"sink": mode, "target": target}


def cmd_analyze(rest: list[str]) -> int:
    from ops import analysis

    return int(analysis.main(rest) or 0)


def find_live_run(run: str, runs_dir: str) -> tuple[str, dict, object]:
    """(run id, resolved scenario or {}, BusConfig or None) for `run`, a run directory or a run id under
    `runs_dir`. The launcher writes the run's bus endpoints (`bus.json`) and resolved scenario there; without
    them the monitor joins with the environment's endpoints (AIAUV_ZENOH_CONNECT)."""
    import json
    from pathlib import Path

    from bus.config import from_mapping
    from bus.session import BusConfig
    from ops.launcher import BUS_FILE

    path = Path(run)
    run_dir = path if path.is_dir() else Path(runs_dir) / run
    run_id = run_dir.name if path.is_dir() else run
    scenario, bus = {}, None
    if (run_dir / "scenario.json").is_file():
        scenario = json.loads((run_dir / "scenario.json").read_text())
    if (run_dir / BUS_FILE).is_file():
        bus = from_mapping(BusConfig, json.loads((run_dir / BUS_FILE).read_text()), "bus")
        if (run_dir / "access" / "monitor.json").is_file():  # bus.access: join as the monitor
            bus = bus.for_process("monitor", {"AIAUV_ZENOH_ACCESS_DIR": str(run_dir / "access")})
    return run_id, scenario, bus


def cmd_monitor(args: argparse.Namespace) -> int:
    from ops import monitor

    run_id, scenario, bus = find_live_run(args.run_id, args.runs)
    if bus is None:
        print(f"ops monitor: no {args.runs}/{run_id}/bus.json; joining with the environment's endpoints",
              file=sys.stderr)
    monitor.attach(run_id, scenario=scenario, bus_config=bus, **_sink(args.rerun))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from ops import monitor

    print(monitor.replay(args.file, **_sink(args.rerun)))
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ops", description="Operate the Eelume AIAUV software-in-the-loop rig.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="run a scenario (default: the short 2020 inspection case)")
    r.add_argument("scenario", nargs="?", default=None, help="scenario name or file (see `ops scenarios`)")
    for parser_ in (r, sub.add_parser("check", help="validate a scenario")):
        if parser_ is not r:
            parser_.add_argument("scenario", help="scenario name or file")
        parser_.add_argument("--controller", metavar="LAW", help="control law (controller.law)")
        parser_.add_argument("--preset", metavar="NAME", help="gain preset (controller.preset)")
        parser_.add_argument("--observer", choices=("ekf", "hosmo", "truth-velocity"))
        parser_.add_argument("--profile", choices=("ideal", "lab"), help="plant (and mocap) profile")
        parser_.add_argument("--mode", choices=("lockstep", "realtime"))
        parser_.add_argument("--duration", type=float, metavar="S", help="sim time [s]")
        parser_.add_argument("--seed", type=int, metavar="N")
        parser_.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="any scenario key")
    r.add_argument("--out", default="runs", metavar="DIR", help="parent of the run directory (default: runs)")
    r.add_argument(
        "--rerun",
        nargs="+",
        metavar="MODE",
        help="spawn | connect [URL] | save [FILE.rrd] | off (default off)",
    )
    r.add_argument("--no-report", action="store_true", help="skip the analysis and report after the run")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--without", action="append", default=[], metavar="NODE",
                   help="do not start NODE here: wait for it (`ops node NODE ...` on another computer)")
    sub.add_parser("scenarios", help="list the scenarios")
    sub.add_parser("analyze", help="metrics and report from run logs", add_help=False)
    m = sub.add_parser("monitor", help="attach Rerun to a live run")
    m.add_argument("run_id", help="run id (looked up under --runs) or run directory")
    m.add_argument("--runs", default="runs", metavar="DIR", help="where `ops run` put it (default: runs)")
    m.add_argument("--rerun", nargs="+", metavar="MODE", help="spawn (default) | connect URL | save FILE.rrd")
    rp = sub.add_parser("replay", help="send a finished MCAP log to Rerun")
    rp.add_argument("file")
    rp.add_argument(
        "--rerun", nargs="+", metavar="MODE", help="spawn (default) | connect URL | save FILE.rrd"
    )
    from ops import operate

    operate.add_parsers(sub)
    return p


def _operate_commands() -> dict:
    from ops import operate

    return operate.COMMANDS


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "analyze":
        return cmd_analyze(argv[1:])
    p = parser()
    args = p.parse_args(argv)
    if args.command is None:
        p.print_help()
        return 2
    try:
        return {
            "run": cmd_run,
            "scenarios": cmd_scenarios,
            "check": cmd_check,
            "monitor": cmd_monitor,
            "replay": cmd_replay,
            **_operate_commands(),
        }[args.command](args)
    except ConfigError as exc:
        print(f"ops {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
