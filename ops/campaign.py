"""Campaigns (issue 9): one command runs a matrix of runs and writes the comparison table (docs/campaigns.md).

A campaign file (``ops/campaigns/*.toml``) names a scenario, a ``[matrix]`` of override lists and the seeds;
its runs are the cartesian product x seeds plus the ``[[campaign.runs]]`` entries (each x seeds unless it
gives its own ``seed``). `load` validates every run's scenario (``ops.scenario.load`` with the run's
overrides) before anything starts; an error names the run and the key.

`run_campaign` runs the pending runs, each an independent job (`run_job`) with its own run directory
``CAMPAIGN/runs/<scenario>-<hash>`` (hash: sha256 of the resolved scenario, 12 hex), on one of two executors:

- ``local``: each job is a child process (``python -m ops.campaign --job -``), at most ``workers`` at once;
- ``dask``: the same `run_job` submitted to a ``distributed.Client`` (a LocalCluster, or ``--scheduler``).
  Storage: ``shared`` (the job writes into the campaign directory, which the worker sees at the same path)
  or ``bytes`` (the job runs in a temporary directory on the worker and returns the run directory as a
  gzipped tar, unpacked here: no shared file system needed). Default: shared on a LocalCluster, bytes with
  a scheduler.

A run whose ``result.json`` says completed (and whose ``metrics.json`` exists) is not run again; any other
run directory found there is moved to ``CAMPAIGN/attempts/`` and the run is redone. Real-time runs measure
the machine: they run one at a time with nothing beside them. Ctrl-C stops the running jobs (their logs are
kept, marked interrupted) and keeps every finished run. Exit codes: 0 all completed; 1 some run failed;
2 a bad campaign (nothing started); 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import itertools
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bus.config import ConfigError

CAMPAIGN_DIR = Path(__file__).with_name("campaigns")
RUNS = "runs"
ATTEMPTS = "attempts"
RESULT = "result.json"
RUN_INFO = "campaign_run.json"
PLAN = "campaign.json"
JOB_LOG = "job.log"
CAMPAIGN_KEYS = ("name", "description", "scenario", "duration_s", "seeds", "thesis", "where", "runs")
SPECIAL = ("scenario",)
"""Matrix / run-entry keys that are not overrides: ``scenario`` (a scenario name or file per run)."""
NOT_IN_MATRIX = {"seed": "campaign.seeds", "duration": "campaign.duration_s"}
EXECUTORS = ("local", "dask")
STORAGES = ("auto", "shared", "bytes")
INCOMPLETE = "incomplete log"
"""A run reported completed by the launcher whose MCAP lacks clock ticks: recorded failed (redone on a
restart), since its metrics would describe part of the run."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: its matrix values, seed, scenario and the validated resolved scenario."""

    index: int
    values: dict[str, Any]
    seed: int
    scenario: str
    resolved: dict[str, Any]
    digest: str
    mode: str
    duration_s: float

    @property
    def run_id(self) -> str:
        return f"{self.resolved['scenario']['name']}-{self.digest}"

    @property
    def label(self) -> str:
        return " ".join([*(f"{k}={v}" for k, v in self.values.items()), f"seed={self.seed}"])

    def info(self, c: Campaign) -> dict[str, Any]:
        """What the run directory records about its place in the campaign (``campaign_run.json``): enough
        for ``ops analyze CAMPAIGN_DIR`` to rebuild the table from the run directories alone."""
        return {
            "campaign": c.name,
            "thesis": list(c.thesis),
            "where": c.where,
            "keys": list(c.keys),
            "index": self.index,
            "run_id": self.run_id,
            "digest": self.digest,
            "values": self.values,
            "seed": self.seed,
            "scenario": self.scenario,
            "label": self.label,
            "mode": self.mode,
            "duration_s": self.duration_s,
        }


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    description: str
    scenario: str
    duration_s: float | None
    seeds: tuple[int, ...]
    thesis: tuple[str, ...]
    where: dict[str, dict[str, Any]]
    matrix: dict[str, list[Any]]
    runs: tuple[RunSpec, ...]
    path: Path | None = None
    keys: tuple[str, ...] = field(default=())
    """Every value name any run sets (matrix keys first, then those of the extra entries)."""

    @property
    def sim_s(self) -> float:
        return sum(r.duration_s for r in self.runs)


# ------------------------------------------------------------------------------------------ loading


def find(name_or_path: str | Path) -> Path:
    """The campaign file for a name (``thesis_6_5_6_6``), a file name or a path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        return p
    candidate = CAMPAIGN_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if candidate.is_file():
        return candidate
    names = ", ".join(sorted(f.stem for f in CAMPAIGN_DIR.glob("*.toml")))
    raise ConfigError("campaign", f"no campaign {str(name_or_path)!r} (a file, or one of: {names})")


def overrides_for(values: Mapping[str, Any]) -> dict[str, Any]:
    """``{"section.key": value}`` of one run's values: `ops run` option names through ``ops.cli`` (so that
    ``profile`` also sets the mocap profile and ``observer = "truth-velocity"`` means ``truth``, as there),
    dotted keys as they are."""
    from ops.cli import overrides_from
    from ops.scenario import CLI_OVERRIDES

    options = {k: v for k, v in values.items() if k in CLI_OVERRIDES}
    out = overrides_from(argparse.Namespace(set=None, **options))
    out.update({k: v for k, v in values.items() if "." in k})
    return out


def _check_key(key: str, where: str) -> None:
    from ops.scenario import CLI_OVERRIDES

    if key in NOT_IN_MATRIX:
        raise ConfigError(f"{where}.{key}", f"set it in {NOT_IN_MATRIX[key]}, not per run")
    if key in SPECIAL or key in CLI_OVERRIDES or ("." in key and all(key.split("."))):
        return
    names = ", ".join(k for k in (*SPECIAL, *CLI_OVERRIDES) if k not in NOT_IN_MATRIX)
    raise ConfigError(f"{where}.{key}", f"not an `ops run` override ({names}) nor a dotted scenario key")


def digest(resolved: Mapping[str, Any]) -> str:
    """12 hex of the sha256 of the resolved scenario (canonical JSON): the run's identity."""
    from ops.scenario import _json_default

    text = json.dumps(resolved, sort_keys=True, default=_json_default, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def parse(raw: Mapping[str, Any], path: Path | None = None) -> Campaign:
    """Validate a campaign mapping and every run's scenario (see module docstring)."""
    from ops import scenario as scen
    from ops import thesis_tables

    for key in raw:
        if key not in ("campaign", "matrix"):
            raise ConfigError(str(key), "unknown section (a campaign has [campaign] and [matrix])")
    c = raw.get("campaign")
    if not isinstance(c, Mapping):
        raise ConfigError("campaign", "missing section [campaign] (at least its name and seeds)")
    for key in c:
        if key not in CAMPAIGN_KEYS:
            import difflib

            close = difflib.get_close_matches(str(key), CAMPAIGN_KEYS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (keys: {', '.join(CAMPAIGN_KEYS)})"
            raise ConfigError(f"campaign.{key}", "unknown key" + hint)
    name = c.get("name", "")
    if not isinstance(name, str) or not name or any(ch in name for ch in "/*?# "):
        raise ConfigError(
            "campaign.name", f"must be a non-empty name without '/', '*', '?', '#', spaces: {name!r}"
        )
    for key in ("description", "scenario"):
        if not isinstance(c.get(key, ""), str):
            raise ConfigError(f"campaign.{key}", f"must be a string, got {c[key]!r}")
    duration = c.get("duration_s")
    if duration is not None and (
        isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 < duration < 1e5
    ):
        raise ConfigError("campaign.duration_s", f"must be a number of seconds > 0, got {duration!r}")
    seeds = c.get("seeds")
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    ):
        raise ConfigError("campaign.seeds", f"must be a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError("campaign.seeds", f"repeats a seed: {seeds}")
    thesis = c.get("thesis", [])
    if not isinstance(thesis, list) or not all(isinstance(t, str) for t in thesis):
        raise ConfigError("campaign.thesis", f'must be a list of table numbers such as "6.5", got {thesis!r}')
    for i, ref in enumerate(thesis):
        try:
            thesis_tables.parse_ref(ref)
        except ValueError as exc:
            raise ConfigError(f"campaign.thesis[{i}]", str(exc)) from None
    where = c.get("where", {})
    if not isinstance(where, Mapping):
        raise ConfigError("campaign.where", "must be a table: thesis reference -> {value name = value}")
    for ref, filt in where.items():
        if ref not in thesis:
            raise ConfigError(f"campaign.where.{ref}", f"is not one of campaign.thesis {thesis}")
        if not isinstance(filt, Mapping):
            raise ConfigError(f"campaign.where.{ref}", "must be a table {value name = value}")
    matrix = raw.get("matrix", {})
    if not isinstance(matrix, Mapping):
        raise ConfigError("matrix", "must be a table {name = [values]}")
    for key, values in matrix.items():
        _check_key(str(key), "matrix")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"matrix.{key}", f"must be a non-empty list of values, got {values!r}")
    extra = c.get("runs", [])
    if not isinstance(extra, list) or not all(isinstance(e, Mapping) for e in extra):
        raise ConfigError("campaign.runs", "must be [[campaign.runs]] tables")
    entries: list[tuple[dict[str, Any], list[int]]] = []
    if matrix or not extra:
        keys = list(matrix)
        for combo in itertools.product(*(matrix[k] for k in keys)):
            entries.append((dict(zip(keys, combo, strict=True)), list(seeds)))
    for i, e in enumerate(extra):
        values = {}
        for key, value in e.items():
            if key == "seed":
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    raise ConfigError(f"campaign.runs[{i}].seed", f"must be an integer >= 0, got {value!r}")
                continue
            _check_key(str(key), f"campaign.runs[{i}]")
            if isinstance(value, list) and not str(key).startswith("faults."):
                raise ConfigError(
                    f"campaign.runs[{i}].{key}", "one value per run entry (lists go in [matrix])"
                )
            values[str(key)] = value
        entries.append((values, [e["seed"]] if "seed" in e else list(seeds)))
    default_scenario = c.get("scenario") or scen.DEFAULT_SCENARIO
    runs: list[RunSpec] = []
    seen: dict[str, RunSpec] = {}
    for values, run_seeds in entries:
        for seed in run_seeds:
            index = len(runs) + 1
            spec_label = " ".join([*(f"{k}={v}" for k, v in values.items()), f"seed={seed}"])
            overrides = overrides_for(values)
            overrides["scenario.seed"] = seed
            if duration is not None:
                overrides.setdefault("scenario.duration_s", float(duration))
            scenario_name = str(values.get("scenario", default_scenario))
            try:
                sc = scen.load(scenario_name, overrides)
            except ConfigError as exc:
                raise ConfigError(f"run {index} ({spec_label})", str(exc)) from None
            if sc.unchecked:
                why = "; ".join(f"[{k}] {v}" for k, v in sc.unchecked.items())
                raise ConfigError(f"run {index} ({spec_label})", f"sections not validated here: {why}")
            resolved = json.loads(json.dumps(sc.resolved(), default=scen._json_default))
            spec = RunSpec(
                index,
                dict(values),
                seed,
                scenario_name,
                resolved,
                digest(resolved),
                sc.scenario.mode,
                sc.scenario.duration_s,
            )
            if spec.digest in seen:
                raise ConfigError(
                    f"run {index} ({spec_label})",
                    f"resolves to the same scenario as run {seen[spec.digest].index} "
                    f"({seen[spec.digest].label})",
                )
            seen[spec.digest] = spec
            runs.append(spec)
    keys = tuple(dict.fromkeys(k for values, _ in entries for k in values))
    return Campaign(
        name=name,
        description=str(c.get("description", "")),
        scenario=default_scenario,
        duration_s=float(duration) if duration is not None else None,
        seeds=tuple(seeds),
        thesis=tuple(thesis),
        where={k: dict(v) for k, v in where.items()},
        matrix={k: list(v) for k, v in matrix.items()},
        runs=tuple(runs),
        path=path,
        keys=keys,
    )


def load(name_or_path: str | Path) -> Campaign:
    """Find, parse and validate a campaign file (every run's scenario included)."""
    path = find(name_or_path)
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError("campaign", f"cannot read {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("campaign", f"{path}: not valid TOML: {exc}") from exc
    return parse(raw, path)


def list_campaigns(directory: Path = CAMPAIGN_DIR) -> list[tuple[str, str, str]]:
    """(name, runs and sim time, description) of every shipped campaign; broken ones with their error."""
    rows = []
    for f in sorted(Path(directory).glob("*.toml")):
        try:
            c = load(f)
            rows.append((f.stem, f"{len(c.runs):>3} runs {c.sim_s:>7g} s", c.description))
        except ConfigError as exc:
            rows.append((f.stem, "INVALID", str(exc)))
    return rows


# ------------------------------------------------------------------------------------------ the job


def run_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """Run one campaign run and analyse it: the job both executors run (in a child process locally, in a
    Dask worker otherwise). `job`: run_id, resolved (scenario mapping), info (``campaign_run.json``),
    runs_dir (the campaign's runs directory), storage ("shared": write there; "bytes": run in a temporary
    directory and return the run directory as ``result["tar"]``, a gzipped tar). Never raises for a failed
    run: the result's ``status`` is completed | failed | interrupted, with the ``reason``."""
    from ops import analysis, launcher
    from ops import scenario as scen

    run_id = str(job["run_id"])
    storage = job.get("storage", "shared")
    base = Path(job["runs_dir"]) if storage == "shared" else Path(tempfile.mkdtemp(prefix="aiauv-campaign-"))
    run_dir = base / run_id
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / RUN_INFO).write_text(json.dumps(job.get("info", {}), indent=2) + "\n")
    result: dict[str, Any] = {
        "run_id": run_id,
        "status": "failed",
        "reason": "",
        "sim_s": 0.0,
        "wall_s": 0.0,
        "host": socket.gethostname(),
        "started": time.time(),
    }
    t0 = time.monotonic()
    try:
        sc = scen.validate(job["resolved"])
        outcome, run_dir = launcher.run_scenario(sc, base, progress=False, run_id=run_id)
        result.update(sim_s=outcome.sim_time_s, reason=outcome.reason)
        if outcome.ok:
            metrics = analysis.analyze(run_dir, report=False)
            recorded = metrics["integrity"]["topics"].get("clock", {}).get("messages", 0)
            if recorded < outcome.ticks:  # a completed run whose log lost ticks is no data point
                result["reason"] = (
                    f"{INCOMPLETE}: {launcher.MCAP_NAME} has {recorded} clock ticks of the {outcome.ticks} "
                    f"the run made (the recorder fell behind)"
                )
            else:
                result["status"] = "completed"
        else:
            result["status"] = "interrupted" if outcome.interrupted else "failed"
            if outcome.failed_node:
                result["failed_node"] = outcome.failed_node
    except KeyboardInterrupt:
        result.update(status="interrupted", reason="interrupted before the run started or during analysis")
    except Exception as exc:  # noqa: BLE001 - a job's failure is its result, the campaign goes on
        result["reason"] = f"{type(exc).__name__}: {exc}"
    result.update(wall_s=time.monotonic() - t0, ended=time.time())
    (run_dir / RESULT).write_text(json.dumps(result, indent=2) + "\n")
    if storage == "bytes":
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            tar.add(run_dir, arcname=run_id)
        shutil.rmtree(base, ignore_errors=True)
        result["tar"] = buf.getvalue()
    return result


def unpack(tar_bytes: bytes, runs_dir: Path, run_id: str) -> None:
    """Unpack a job's returned run directory into `runs_dir` (only members under `run_id`/)."""
    target = Path(runs_dir) / run_id
    if target.exists():
        shutil.rmtree(target)
    with tarfile.open(fileobj=io.BytesIO(tar_bytes), mode="r:gz") as tar:
        members = [
            m
            for m in tar.getmembers()
            if (m.name == run_id or m.name.startswith(run_id + "/")) and (m.isfile() or m.isdir())
        ]
        tar.extractall(runs_dir, members=members, filter="data")


def read_result(run_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((Path(run_dir) / RESULT).read_text())
    except (OSError, ValueError):
        return None


def is_complete(run_dir: Path) -> bool:
    r = read_result(run_dir)
    return bool(r and r.get("status") == "completed" and (Path(run_dir) / "metrics.json").is_file())


# ------------------------------------------------------------------------------------------ executors


def _job_preexec() -> None:
    """In a local job's child, before exec: die with the campaign (ops.launcher._die_with_parent) and take
    SIGINT by default even if the campaign was started with it ignored (a shell's background job), so the
    Ctrl-C that `LocalExecutor.interrupt` forwards stops the run cleanly."""
    from ops.launcher import _die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    _die_with_parent()


class LocalExecutor:
    """Jobs as child processes (``python -m ops.campaign --job -``, the job on stdin), each in its own
    session (Ctrl-C is forwarded by `interrupt`, once), output in ``RUN/job.log``."""

    name = "local"

    def __init__(self, workers: int):
        self.capacity = max(1, int(workers))
        self.procs: dict[str, tuple[subprocess.Popen, dict, Any]] = {}

    def submit(self, job: dict) -> None:
        run_dir = Path(job["runs_dir"]) / job["run_id"]
        run_dir.mkdir(parents=True, exist_ok=True)
        log = open(run_dir / JOB_LOG, "wb")  # noqa: SIM115 - closed in poll
        proc = subprocess.Popen(
            [sys.executable, "-m", "ops.campaign", "--job", "-"],
            stdin=subprocess.PIPE,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_job_preexec,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        assert proc.stdin is not None
        proc.stdin.write(json.dumps(job).encode())
        proc.stdin.close()
        self.procs[job["run_id"]] = (proc, job, log)

    def poll(self) -> list[tuple[dict, dict]]:
        done = []
        for run_id, (proc, job, log) in list(self.procs.items()):
            rc = proc.poll()
            if rc is None:
                continue
            log.close()
            del self.procs[run_id]
            result = read_result(Path(job["runs_dir"]) / run_id)
            if result is None:
                how = f"killed by {signal.Signals(-rc).name}" if rc < 0 else f"exited with code {rc}"
                result = {
                    "run_id": run_id,
                    "status": "failed",
                    "sim_s": 0.0,
                    "reason": f"the job process {how} before recording a result "
                    f"(log: {RUNS}/{run_id}/{JOB_LOG})",
                }
            done.append((job, result))
        return done

    def interrupt(self, timeout_s: float = 20.0) -> None:
        for proc, _, _ in self.procs.values():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
        end = time.monotonic() + timeout_s
        for proc, _, _ in self.procs.values():
            try:
                proc.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5.0)

    def close(self) -> None:
        pass


class DaskExecutor:
    """`run_job` submitted to a ``distributed.Client``: a LocalCluster of `workers` single-threaded worker
    processes on loopback, or the scheduler at `scheduler` (``tcp://host:8786``). Capacity: the cluster's
    worker threads."""

    name = "dask"

    def __init__(self, workers: int, scheduler: str | None, storage: str):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ConfigError(
                "--executor", f"dask needs the [cluster] extra: pip install 'aiauv-rig[cluster]' ({exc})"
            ) from None
        import logging

        self.cluster = None
        if scheduler:
            self.client = Client(scheduler, timeout="30s")
        else:
            self.cluster = LocalCluster(
                n_workers=max(1, int(workers)),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = Client(self.cluster)
        info = self.client.scheduler_info()
        self.capacity = max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))
        self.storage = storage
        self.futures: dict[str, tuple[Any, dict]] = {}

    def submit(self, job: dict) -> None:
        fut = self.client.submit(run_job, job, key=f"aiauv-run-{job['run_id']}-{time.time_ns()}", pure=False)
        self.futures[job["run_id"]] = (fut, job)

    def poll(self) -> list[tuple[dict, dict]]:
        done = []
        for run_id, (fut, job) in list(self.futures.items()):
            if not fut.done():
                continue
            del self.futures[run_id]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker is one failed run
                result = {
                    "run_id": run_id,
                    "status": "failed",
                    "sim_s": 0.0,
                    "reason": f"the Dask job failed: {type(exc).__name__}: {exc}",
                }
            tar = result.pop("tar", None)
            if tar is not None:
                unpack(tar, Path(job["runs_dir"]), run_id)
            elif job.get("storage") == "bytes" or read_result(Path(job["runs_dir"]) / run_id) is None:
                rd = Path(job["runs_dir"]) / run_id
                rd.mkdir(parents=True, exist_ok=True)
                (rd / RUN_INFO).write_text(json.dumps(job.get("info", {}), indent=2) + "\n")
                (rd / RESULT).write_text(json.dumps(result, indent=2) + "\n")
            done.append((job, result))
        return done

    def interrupt(self, timeout_s: float = 20.0) -> None:
        for fut, _ in self.futures.values():
            fut.cancel()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


# ------------------------------------------------------------------------------------------ progress


def _hms(s: float) -> str:
    s = int(round(max(0.0, s)))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class CampaignProgress:
    """Runs done / running / failed, sim seconds per wall second (finished runs' sim time over the wall
    time since the start), an ETA (the pending runs' sim time at that rate). One updating line on a
    terminal; plain lines (on each change and every `PLAIN_S`) otherwise."""

    PLAIN_S = 10.0

    def __init__(self, total: int, skipped: int, pending_sim_s: float, out=None):
        self.out = out or sys.stderr
        self.total, self.skipped = total, skipped
        self.done = self.failed = self.running = 0
        self.sim_done = 0.0
        self.pending_sim_s = pending_sim_s
        self.t0 = time.monotonic()
        self._last = 0.0
        self.tty = bool(getattr(self.out, "isatty", lambda: False)())

    def line(self) -> str:
        wall = time.monotonic() - self.t0
        rate = self.sim_done / wall if wall > 0 and self.sim_done > 0 else 0.0
        eta = f"ETA {_hms(self.pending_sim_s / rate)}" if rate > 0 else "ETA --"
        return (
            f"campaign: {self.skipped + self.done}/{self.total} done ({self.skipped} before), "
            f"{self.running} running, {self.failed} failed; {rate:.2f} sim s/wall s; {eta}; "
            f"wall {_hms(wall)}"
        )

    def note(self, text: str) -> None:
        """A line of its own (a run started or ended), then the status line."""
        if self.tty:
            self.out.write("\r\x1b[K" + text + "\n")
        else:
            self.out.write(text + "\n")
        self.draw(force=True)

    def draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.tty:
            self.out.write("\r" + self.line() + "\x1b[K")
        elif force or now - self._last >= self.PLAIN_S:
            self.out.write(self.line() + "\n")
        else:
            return
        self._last = now
        self.out.flush()

    def finish(self) -> None:
        if self.tty:
            self.out.write("\r" + self.line() + "\x1b[K\n")
        else:
            self.out.write(self.line() + "\n")
        self.out.flush()


# ------------------------------------------------------------------------------------------ the campaign


@dataclass
class CampaignResult:
    directory: Path
    completed: int = 0
    skipped: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    interrupted: bool = False
    ran: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    """Wall time of the runs (the report after them excluded)."""

    @property
    def exit_code(self) -> int:
        return 130 if self.interrupted else (1 if self.failed else 0)


def _prepare_dir(c: Campaign, directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / RUNS).mkdir(exist_ok=True)
    if c.path is not None:
        shutil.copyfile(c.path, directory / "campaign.toml")
    plan = {
        "name": c.name,
        "description": c.description,
        "scenario": c.scenario,
        "thesis": list(c.thesis),
        "where": c.where,
        "keys": list(c.keys),
        "matrix": c.matrix,
        "seeds": list(c.seeds),
        "runs": [r.info(c) for r in c.runs],
    }
    (directory / PLAN).write_text(json.dumps(plan, indent=2) + "\n")


def _set_aside(run_dir: Path, directory: Path) -> None:
    """Move an incomplete run directory to ``attempts/<run_id>.<n>`` (kept, never deleted)."""
    attempts = directory / ATTEMPTS
    attempts.mkdir(exist_ok=True)
    n = 1
    while (attempts / f"{run_dir.name}.{n}").exists():
        n += 1
    run_dir.rename(attempts / f"{run_dir.name}.{n}")


def run_campaign(
    c: Campaign,
    directory: Path,
    *,
    workers: int = 1,
    executor: Any = "local",
    scheduler: str | None = None,
    storage: str = "auto",
    out=None,
    report: bool = True,
) -> CampaignResult:
    """Run the runs of `c` not yet completed in `directory`, then write the campaign's table and report
    (``ops.campaign_report.analyze_campaign``). See the module docstring."""
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise ConfigError("--executor", f"must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if storage not in STORAGES:
        raise ConfigError("--storage", f"must be one of {', '.join(STORAGES)}, got {storage!r}")
    if storage == "auto":
        storage = "bytes" if executor == "dask" and scheduler else "shared"
    name = executor if isinstance(executor, str) else getattr(executor, "name", "custom")
    out = out or sys.stderr
    directory = Path(directory)
    _prepare_dir(c, directory)
    runs_dir = (directory / RUNS).resolve()
    result = CampaignResult(directory)
    pending: list[RunSpec] = []
    for r in c.runs:
        rd = runs_dir / r.run_id
        if is_complete(rd):
            result.skipped += 1
            continue
        if rd.exists():
            _set_aside(rd, directory)
        pending.append(r)
    realtime = [r for r in pending if r.mode == "realtime"]
    print(
        f"campaign {c.name}: {len(c.runs)} runs ({result.skipped} already completed, {len(pending)} to run, "
        f"{sum(r.duration_s for r in pending):g} s of sim time), executor {name}, storage {storage}; "
        f"directory {directory}",
        file=out,
    )
    if realtime:
        print(
            f"campaign {c.name}: {len(realtime)} real-time run(s): they measure the machine, so they run one "
            f"at a time with nothing beside them",
            file=out,
        )
    progress = CampaignProgress(len(c.runs), result.skipped, sum(r.duration_s for r in pending), out)
    ex = None
    running: dict[str, RunSpec] = {}
    try:
        if pending and not isinstance(executor, str):
            ex = executor  # an object with capacity, submit, poll, interrupt, close (tests; other executors)
        elif pending:
            ex = LocalExecutor(workers) if executor == "local" else DaskExecutor(workers, scheduler, storage)
        queue = list(pending)
        while queue or running:
            for job, res in ex.poll() if ex else []:
                spec = running.pop(job["run_id"])
                progress.running -= 1
                progress.pending_sim_s -= spec.duration_s
                if res.get("status") == "completed":
                    progress.done += 1
                    progress.sim_done += float(res.get("sim_s") or 0.0)
                    result.completed += 1
                    progress.note(
                        f"  done    {spec.run_id}  {spec.label}  ({res.get('wall_s', 0):.1f} s wall)"
                    )
                else:
                    progress.failed += 1
                    result.failed.append((spec.run_id, str(res.get("reason", ""))))
                    progress.note(f"  FAILED  {spec.run_id}  {spec.label}: {res.get('reason', '')}")
                result.ran.append(spec.run_id)
            rt_running = any(s.mode == "realtime" for s in running.values())
            while queue and ex is not None and len(running) < ex.capacity and not rt_running:
                nxt = queue[0]
                if nxt.mode == "realtime" and running:
                    # a real-time run waits for an empty machine; lockstep runs behind it may go first
                    lock = next((r for r in queue if r.mode != "realtime"), None)
                    if lock is None:
                        break
                    nxt = lock
                queue.remove(nxt)
                job = {
                    "run_id": nxt.run_id,
                    "resolved": nxt.resolved,
                    "info": nxt.info(c),
                    "runs_dir": str(runs_dir),
                    "storage": storage,
                }
                ex.submit(job)
                running[nxt.run_id] = nxt
                progress.running += 1
                progress.note(f"  start   {nxt.run_id}  {nxt.label}")
                rt_running = nxt.mode == "realtime"
            progress.draw()
            time.sleep(0.2)
    except KeyboardInterrupt:
        result.interrupted = True
        print(
            f"\ncampaign {c.name}: interrupted: stopping {len(running)} running run(s); finished runs "
            f"are kept",
            file=out,
        )
        if ex is not None:
            old = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                ex.interrupt()
                for job, res in ex.poll():
                    running.pop(job["run_id"], None)
                    if res.get("status") == "completed":
                        result.completed += 1
            finally:
                signal.signal(signal.SIGINT, old)
    finally:
        if ex is not None:
            ex.close()
    progress.finish()
    result.wall_s = time.monotonic() - progress.t0
    if not report:
        return result
    from ops import campaign_report

    try:
        campaign_report.analyze_campaign(directory, out=out)
    except Exception as exc:  # noqa: BLE001 - the runs are on disk; `ops analyze DIR` can redo this
        print(
            f"campaign {c.name}: the campaign report failed: {type(exc).__name__}: {exc} "
            f"(redo: ops analyze {directory})",
            file=out,
        )
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m ops.campaign --job -``: run one job read from stdin (the local executor's child)."""
    p = argparse.ArgumentParser(prog="python -m ops.campaign")
    p.add_argument("--job", required=True, help="'-' (stdin) or a JSON file")
    args = p.parse_args(argv)
    text = sys.stdin.read() if args.job == "-" else Path(args.job).read_text()
    result = run_job(json.loads(text))
    print(f"{result['run_id']}: {result['status']}: {result.get('reason', '')}")
    return 0 if result["status"] == "completed" else (130 if result["status"] == "interrupted" else 1)


if __name__ == "__main__":
    sys.exit(main())
