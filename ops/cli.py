"""The ``ops`` command (console script; also ``python -m ops``): what the operator touches (issue 5).

    ops run [SCENARIO] [--controller LAW] [--preset NAME] [--observer ekf|hosmo|truth-velocity]
            [--profile ideal|lab] [--mode lockstep|realtime] [--transport zenoh|inproc] [--duration S]
            [--seed N] [--out DIR]
            [--rerun spawn|connect[=URL]|save[=FILE.rrd]|off] [--set SECTION.KEY=VALUE ...]
            [--no-report] [--strict]
    ops scenarios [--json]        one line per scenario file
    ops check SCENARIO [--json]   validate; print the resolved summary or the error naming the key (exit 2)
    ops analyze RUN... [--thesis TABLE] [--json]  (ops.analysis)
    ops campaign NAME|FILE [--workers N] [--executor local|dask] [--scheduler ADDRESS] [--out DIR]
                 [--storage auto|shared|bytes]   a matrix of runs and its table (ops.campaign)
    ops campaigns                 one line per shipped campaign
    ops analyze CAMPAIGN_DIR [--reanalyze]   campaign.csv and campaign.md (ops.campaign_report)
    ops monitor RUN_ID [--rerun ...]         attach Rerun to a live run (ops.monitor)
    ops replay FILE.mcap [--rerun ...]       send a finished log to Rerun (ops.monitor)
    ops estop RUN / ops arm RUN              disarm / re-arm the driver of a live run (ops.operate)
    ops node NAME --run RUN --connect EP     one rig node on its own, e.g. on another computer (ops.operate)
    ops export RUN --ros2 OUT.mcap           the log as ROS 2 messages (ops.export; extra [ros2])
    ops --version

``--json`` (ops.jsonout) prints one JSON document on stdout instead of the text; exit codes are unchanged.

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
from ops.jsonout import add_json_flag, emit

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


def _rerun(value: str | list[str] | None) -> tuple[str, str]:
    """(mode, target) from ``--rerun spawn | connect[=URL] | save[=FILE.rrd] | off``: one word, so a scenario
    after it is never taken for its file (``--rerun save inspection_2020`` saves to the default file)."""
    if not value:
        return "off", ""
    if isinstance(value, list):  # a caller's list of words (the old spelling)
        value = "=".join(value)
    mode, sep, rest = value.partition("=")
    if mode not in ("spawn", "connect", "save", "off"):
        raise ConfigError("--rerun", f"must be spawn, connect[=URL], save[=FILE.rrd] or off, got {value!r}")
    if mode == "connect" and "=" in rest:
        raise ConfigError("--rerun", "connect takes one URL (default: the local viewer)")
    if mode in ("spawn", "off") and sep:
        raise ConfigError("--rerun", f"unexpected {rest!r} after {mode!r}")
    if sep and not rest:
        raise ConfigError("--rerun", f"{mode}= needs a value")
    return mode, rest


def cmd_run(args: argparse.Namespace) -> int:
    from ops import launcher, scenario

    try:
        rerun, target = _rerun(args.rerun)
        sc = scenario.load(args.scenario, overrides_from(args))
        if not sc.unchecked:
            scenario.check_processes(sc)  # what each process checks at start, before anything starts
    except ConfigError as exc:
        print(f"ops run: {exc}", file=sys.stderr)
        return 2
    if sc.unchecked:
        why = "; ".join(f"[{k}] {v}" for k, v in sc.unchecked.items())
        print(f"ops run: cannot run {sc.name}: sections not validated: {why}", file=sys.stderr)
        return 2
    try:
        _check_out_dir(Path(args.out))
    except ConfigError as exc:
        print(f"ops run: {exc}", file=sys.stderr)
        return 2
    print(sc.summary(), file=sys.stderr)
    outcome, run_dir = launcher.run_scenario(
        sc,
        Path(args.out),
        rerun=rerun,
        rerun_target=target,
        progress=not args.quiet,
        without=tuple(args.without),
    )
    mcap = run_dir / launcher.MCAP_NAME
    analysis_failed = False
    health = None
    if not args.no_report and mcap.exists():
        try:
            from ops import analysis

            health = analysis.analyze(run_dir, report=True).get("health")
            print(f"report: {run_dir / 'report'}  metrics: {run_dir / 'metrics.json'}", file=sys.stderr)
        except Exception as exc:  # noqa: BLE001 - a failed analysis must not hide the run's own outcome
            analysis_failed = True
            print(f"ops run: analysis failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    verdict = "completed" if outcome.ok else ("INTERRUPTED" if outcome.interrupted else "FAILED")
    why = list(outcome.degraded) + [f["text"] for f in (health or {}).get("findings", [])]
    degraded = outcome.ok and bool(why)
    if degraded:
        verdict = "DEGRADED (" + "; ".join(why) + ")"
    _write_status(run_dir, outcome, health, analysis_failed)
    print(
        f"run {run_dir.name}: {verdict}: {outcome.reason} (sim {outcome.sim_time_s:.2f} s, "
        f"wall {outcome.wall_time_s:.1f} s)",
        file=sys.stderr,
    )
    print(run_dir)
    if outcome.exit_code == 0 and analysis_failed:
        return 1  # the run went well, but what it measured could not be read: not a success
    if outcome.exit_code == 0 and args.strict and degraded:
        return 1
    return outcome.exit_code


def _write_status(run_dir: Path, outcome, health: dict | None, analysis_failed: bool) -> None:
    """Add ``status`` (completed | degraded | failed | interrupted) and the analysis's findings to
    RUN/status.json (the launcher wrote the rest)."""
    import json

    path = run_dir / "status.json"
    try:
        status = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    if not outcome.ok:
        status["status"] = "interrupted" if outcome.interrupted else "failed"
    elif analysis_failed:
        status["status"] = "completed"
        status["analysis"] = "failed"
    else:
        status["status"] = health["status"] if health else "completed"
    findings = [{"kind": "supervisor", "first_s": None, "share": None, "text": t} for t in outcome.degraded]
    findings += health["findings"] if health else []
    if outcome.ok and findings:
        status["status"] = "degraded"
    status["findings"] = findings
    path.write_text(json.dumps(status, indent=2) + "\n")


def _check_out_dir(out: Path) -> None:
    """`--out` exists (or can be made) and takes a file; else a ConfigError naming it (nothing started)."""
    import tempfile

    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".ops-probe-"):
            pass
    except OSError as exc:
        raise ConfigError("--out", f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None


def cmd_scenarios(args: argparse.Namespace) -> int:
    from ops import scenario

    rows = scenario.list_scenarios()
    if args.json:
        emit(
            {
                "scenarios": [
                    {
                        "name": name,
                        "default": name == scenario.DEFAULT_SCENARIO,
                        "valid": info != "INVALID",
                        "summary": " ".join(info.split()),
                        "description": description,
                    }
                    for name, info, description in rows
                ]
            }
        )
        return 0
    width = max((len(r[0]) for r in rows), default=10)
    for name, info, description in rows:
        mark = "*" if name == scenario.DEFAULT_SCENARIO else " "
        print(f"{mark}{name:<{width}}  {info}  {description}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from ops import scenario

    try:
        sc = scenario.load(args.scenario, overrides_from(args))
        if not sc.unchecked:
            scenario.check_processes(sc)
    except ConfigError as exc:
        print(f"ops check: {exc}", file=sys.stderr)
        if args.json:
            emit({"ok": False, "scenario": args.scenario, "error": str(exc), "key": exc.key})
        return 2
    if args.json:
        emit(
            {
                "ok": not sc.unchecked,
                "scenario": sc.name,
                "path": sc.path,
                "unchecked": sc.unchecked,
                "summary": sc.summary(),
                "resolved": sc.resolved(),
            }
        )
        return 2 if sc.unchecked else 0
    print(sc.summary())
    if sc.unchecked:
        print("ops check: some sections could not be validated here (see UNCHECKED)", file=sys.stderr)
        return 2
    print("ok")
    return 0


def _sink(values: str | None) -> dict[str, Any]:
    """ops.monitor's sink arguments; none given: the monitor's default (a viewer, or an .rrd headless)."""
    if not values:
        return {"sink": None}
    mode, target = _rerun(values)
    if mode == "off":
        raise ConfigError("--rerun", "'off' makes no sense here")
    return {"sink": mode, "target": target}


def cmd_analyze(rest: list[str]) -> int:
    from ops import analysis, campaign_report

    if rest and campaign_report.is_campaign_dir(rest[0]):
        return int(campaign_report.main(rest) or 0)
    return int(analysis.main(rest) or 0)


def cmd_campaign(args: argparse.Namespace) -> int:
    from ops import campaign

    c = campaign.load(args.campaign)  # every run's scenario validated before the first starts
    directory = Path(args.out) / c.name
    result = campaign.run_campaign(
        c,
        directory,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        storage=args.storage,
    )
    for run_id, reason in result.failed:
        print(f"ops campaign: run {run_id} failed: {reason}", file=sys.stderr)
    print(directory)
    return result.exit_code


def cmd_campaigns(args: argparse.Namespace) -> int:
    from ops import campaign

    rows = campaign.list_campaigns()
    width = max((len(r[0]) for r in rows), default=10)
    for name, info, description in rows:
        print(f"{name:<{width}}  {info}  {description}")
    return 0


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


MONITOR_LIVE_TIMEOUT_S = 3.0
"""`ops monitor` gives up (exit 2) when no node of the run holds its liveliness token within this time."""


def cmd_monitor(args: argparse.Namespace) -> int:
    from ops import monitor

    run_id, scenario, bus = find_live_run(args.run_id, args.runs)
    run_dir = Path(args.run_id) if Path(args.run_id).is_dir() else Path(args.runs) / run_id
    if (run_dir / "status.json").is_file():
        print(
            f"ops monitor: run {run_id} has finished ({run_dir / 'status.json'}); "
            f"to see it: ops replay {run_dir / 'run.mcap'}",
            file=sys.stderr,
        )
        return 2
    if bus is None:
        print(
            f"ops monitor: no {args.runs}/{run_id}/bus.json; joining with the environment's endpoints",
            file=sys.stderr,
        )
    try:
        monitor.attach(
            run_id,
            scenario=scenario,
            bus_config=bus,
            live_timeout_s=MONITOR_LIVE_TIMEOUT_S,
            **_sink(args.rerun),
        )
    except ValueError as exc:
        print(f"ops monitor: {exc}", file=sys.stderr)
        return 2
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from ops import monitor

    try:
        print(monitor.replay(args.file, **_sink(args.rerun)))
    except ValueError as exc:  # ops.mcapfile.McapFileError: missing, foreign, damaged beyond reading
        print(f"ops replay: {exc}", file=sys.stderr)
        return 2
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from ops import export

    if not args.ros2:
        print("ops export: choose a format: --ros2 OUT.mcap", file=sys.stderr)
        return 2
    try:
        counts = export.export_ros2(args.run, args.ros2)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"ops export: {exc}", file=sys.stderr)
        return 2
    print(f"{args.ros2}: " + ", ".join(f"{t} {n}" for t, n in counts.items()), file=sys.stderr)
    return 0


def version() -> str:
    """The installed package's version (pyproject's), or "unknown" when run from a tree not installed."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _version

    try:
        return _version("aiauv-rig")
    except PackageNotFoundError:
        return "unknown"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ops", description="Operate the Eelume AIAUV software-in-the-loop rig.")
    p.add_argument("--version", action="version", version=f"ops (aiauv-rig) {version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="run a scenario (default: the short 2020 inspection case)")
    r.add_argument("scenario", nargs="?", default=None, help="scenario name or file (see `ops scenarios`)")
    for parser_ in (r, sub.add_parser("check", help="validate a scenario")):
        if parser_ is not r:
            parser_.add_argument("scenario", help="scenario name or file")
            add_json_flag(parser_)
        parser_.add_argument("--controller", metavar="LAW", help="control law (controller.law)")
        parser_.add_argument("--preset", metavar="NAME", help="gain preset (controller.preset)")
        parser_.add_argument("--observer", choices=("ekf", "hosmo", "truth-velocity"))
        parser_.add_argument("--profile", choices=("ideal", "lab"), help="plant (and mocap) profile")
        parser_.add_argument("--mode", choices=("lockstep", "realtime"))
        parser_.add_argument(
            "--transport",
            choices=("zenoh", "inproc"),
            help="zenoh (default: one process per node) or inproc (one process, lockstep)",
        )
        parser_.add_argument("--duration", type=float, metavar="S", help="sim time [s]")
        parser_.add_argument("--seed", type=int, metavar="N")
        parser_.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="any scenario key")
    r.add_argument("--out", default="runs", metavar="DIR", help="parent of the run directory (default: runs)")
    r.add_argument(
        "--rerun",
        metavar="MODE",
        help="spawn | connect[=URL] | save[=FILE.rrd] | off (default off)",
    )
    r.add_argument("--no-report", action="store_true", help="skip the analysis and report after the run")
    r.add_argument(
        "--strict",
        action="store_true",
        help="exit 1 when the run is degraded (diverged, left the volume, saturated, refused input)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument(
        "--without",
        action="append",
        default=[],
        metavar="NODE",
        help="do not start NODE here: wait for it (`ops node NODE ...` on another computer)",
    )
    add_json_flag(sub.add_parser("scenarios", help="list the scenarios"))
    sub.add_parser("analyze", help="metrics and report from run logs", add_help=False)
    c = sub.add_parser("campaign", help="run a campaign: a matrix of runs and its table (docs/campaigns.md)")
    c.add_argument("campaign", help="campaign name or file (see `ops campaigns`)")
    c.add_argument("--workers", type=int, default=1, metavar="N", help="runs at once (default 1)")
    c.add_argument("--executor", choices=("local", "dask"), default="local")
    c.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    c.add_argument(
        "--storage",
        choices=("auto", "shared", "bytes"),
        default="auto",
        help="how run directories come back from Dask workers (default: shared on a "
        "LocalCluster, bytes with --scheduler)",
    )
    c.add_argument(
        "--out",
        default="campaigns",
        metavar="DIR",
        help="parent of the campaign directory DIR/NAME (default: campaigns)",
    )
    sub.add_parser("campaigns", help="list the shipped campaigns")
    m = sub.add_parser("monitor", help="attach Rerun to a live run")
    m.add_argument("run_id", help="run id (looked up under --runs) or run directory")
    m.add_argument("--runs", default="runs", metavar="DIR", help="where `ops run` put it (default: runs)")
    m.add_argument("--rerun", metavar="MODE", help="spawn (default) | connect=URL | save=FILE.rrd")
    rp = sub.add_parser("replay", help="send a finished MCAP log to Rerun")
    rp.add_argument("file")
    rp.add_argument("--rerun", metavar="MODE", help="spawn (default) | connect=URL | save=FILE.rrd")
    ex = sub.add_parser("export", help="write a run's log in another ecosystem's format")
    ex.add_argument("run", help="run directory or .mcap file")
    ex.add_argument("--ros2", metavar="OUT.mcap", help="ROS 2 messages (tf, joint states, poses, wrench)")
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
            "campaign": cmd_campaign,
            "campaigns": cmd_campaigns,
            "export": cmd_export,
            **_operate_commands(),
        }[args.command](args)
    except ConfigError as exc:
        print(f"ops {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
