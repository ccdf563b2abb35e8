"""A campaign's table and report, from its run directories alone (issue 9; docs/campaigns.md).

``ops analyze CAMPAIGN_DIR [--reanalyze]`` (and the end of every ``ops campaign``) reads each
``CAMPAIGN/runs/*/`` (``campaign_run.json``: its matrix values and seed; ``result.json``: status;
``metrics.json``: the metrics of ``ops.analysis``) and writes

- ``campaign.csv``: one row per run: run id, matrix values, seed, status, reason, sim and wall time, then
  every flat metric (`flat_metrics`: ``position_rmse``, ``orientation_rmse``, ``joints_rmse``,
  ``thrust_rms``, ``thrust_rate_rms``, ``task1_position_rmse``, ``compute_ms_p99``, ...);
- ``campaign.md`` with plots (``plots/``): a summary per configuration (the matrix values but the seed):
  mean ± std (min–max) over seeds; for each thesis table of the campaign, per law ours beside the thesis's
  number and their ratio, the ranking of the laws in ours and in the thesis's, bar charts with error bars
  and box plots over seeds; for a sweep (matrix keys that are dotted scenario keys, e.g. preset gains), the
  metrics over the grid.

Units: metrics in SI and radians (the thesis's values are read as rad, ops.thesis_tables).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ops import thesis_tables as tt

MAIN = (
    "position_rmse",
    "orientation_rmse",
    "joints_rmse",
    "thrust_rms",
    "thrust_rate_rms",
    "joint_torque_rms",
    "joint_torque_rate_rms",
)
"""The metrics of the summary table and the sweep plots (the thesis's Tables 6.5/6.6 columns)."""
FIXED = ("run_id", "index", "seed", "status", "reason", "sim_s", "wall_s")


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _leaves(prefix: str, obj: Any, out: dict[str, float]) -> None:
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            k = str(k).replace("/", "_")  # input ages are keyed by topic (mocap/pose)
            _leaves(f"{prefix}_{k}" if prefix else k, v, out)
    elif _num(obj):
        out[prefix] = obj
    elif obj is None and prefix:
        out[prefix] = math.nan


def flat_metrics(m: Mapping[str, Any]) -> dict[str, float]:
    """The numbers of a metrics.json as flat columns: ``<group>_<stat>`` for tracking and inputs,
    ``task<i>_<group>_<stat>`` for SRMTP tasks, timing and integrity leaves by path (``compute_ms_p99``,
    ``mocap_valid_fraction``), ``run_period_s``, ``run_duration_s``. Per-topic counts and events are left
    to metrics.json."""
    out: dict[str, float] = {}
    tracking = dict(m.get("tracking", {}))
    for i, task in enumerate(tracking.pop("tasks", []) or []):
        _leaves(f"task{i + 1}", task, out)
    _leaves("", tracking, out)
    _leaves("", m.get("inputs", {}), out)
    _leaves("", m.get("timing", {}), out)
    integrity = {k: v for k, v in m.get("integrity", {}).items() if k not in ("topics", "events")}
    _leaves("", integrity, out)
    run = m.get("run", {})
    for k in ("period_s", "duration_s"):
        if _num(run.get(k)) or run.get(k) is None:
            out[f"run_{k}"] = run[k] if _num(run.get(k)) else math.nan
    return out


# ------------------------------------------------------------------------------------------ reading


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def collect(directory: Path, reanalyze: bool = False) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(campaign info, one row per run directory) of ``directory/runs/*``; `reanalyze` recomputes each
    completed run's metrics.json from its MCAP first."""
    from ops.campaign import RESULT, RUN_INFO, RUNS

    directory = Path(directory)
    runs_dir = directory / RUNS
    if not runs_dir.is_dir():
        raise ValueError(f"{str(directory)!r} is not a campaign directory (no {RUNS}/)")
    rows, info = [], {}
    for rd in sorted(p for p in runs_dir.iterdir() if p.is_dir()):
        ri = _read_json(rd / RUN_INFO)
        if ri is None:
            continue
        info = info or ri
        res = _read_json(rd / RESULT) or {
            "status": "missing",
            "reason": "no result.json (a job that never ended)",
        }
        status = res.get("status", "missing")
        if reanalyze and status == "completed":
            from ops import analysis

            analysis.analyze(rd, report=False)
        metrics = _read_json(rd / "metrics.json") if status == "completed" else None
        if status == "completed" and metrics is None:
            status, res = "failed", {**res, "reason": "completed but metrics.json is missing or damaged"}
        row: dict[str, Any] = {
            "run_id": rd.name,
            "index": ri.get("index", 0),
            "seed": ri.get("seed"),
            "status": status,
            "reason": res.get("reason", ""),
            "sim_s": res.get("sim_s", math.nan),
            "wall_s": res.get("wall_s", math.nan),
            "values": dict(ri.get("values", {})),
            "label": ri.get("label", rd.name),
        }
        if metrics:
            row["law"] = metrics.get("run", {}).get("law", "")
            row["observer"] = metrics.get("run", {}).get("observer", "")
            row["metrics"] = flat_metrics(metrics)
        rows.append(row)
    rows.sort(key=lambda r: (r["index"], r["run_id"]))
    plan = _read_json(directory / "campaign.json") or {}
    info = {
        "name": plan.get("name", info.get("campaign", directory.name)),
        "description": plan.get("description", ""),
        "thesis": plan.get("thesis", info.get("thesis", [])),
        "where": plan.get("where", info.get("where", {})),
        "keys": plan.get("keys", info.get("keys", [])),
        "planned": len(plan.get("runs", [])) or None,
    }
    return info, rows


def value_keys(info: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> list[str]:
    keys = list(info.get("keys") or [])
    for r in rows:
        keys += [k for k in r["values"] if k not in keys]
    return keys


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return "" if v is None else str(v)


def write_csv(rows: Sequence[Mapping[str, Any]], keys: Sequence[str], path: Path) -> Path:
    metric_cols = sorted(
        {k for r in rows for k in r.get("metrics", {})},
        key=lambda k: (k not in MAIN, MAIN.index(k) if k in MAIN else 0, k),
    )
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run_id", "index", *keys, "seed", "status", "reason", "sim_s", "wall_s", *metric_cols])
        for r in rows:
            m = r.get("metrics", {})
            w.writerow(
                [
                    r["run_id"],
                    r["index"],
                    *(_cell(r["values"].get(k)) for k in keys),
                    r["seed"],
                    r["status"],
                    r["reason"],
                    _cell(r["sim_s"]),
                    _cell(r["wall_s"]),
                    *(_cell(m.get(k, math.nan)) for k in metric_cols),
                ]
            )
    return path


# ------------------------------------------------------------------------------------------ statistics


def _stats(x: Sequence[float]) -> dict[str, float]:
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], float)
    if not a.size:
        return {"n": 0, "mean": math.nan, "std": math.nan, "min": math.nan, "max": math.nan}
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
        "min": float(a.min()),
        "max": float(a.max()),
    }


def _g(x: float, digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def _fmt_stats(s: Mapping[str, float]) -> str:
    if not s["n"]:
        return "–"
    if s["n"] == 1:
        return _g(s["mean"])
    return f"{_g(s['mean'])} ± {_g(s['std'], 2)} ({_g(s['min'])}–{_g(s['max'])})"


def configs(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[tuple[str, list[dict]]]:
    """Completed runs grouped by their values but the seed: (label, rows), in plan order. The label is the
    thesis's algorithm name when only the law tells the groups apart, else the differing values."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        if r["status"] != "completed":
            continue
        k = json.dumps({key: r["values"].get(key) for key in keys}, sort_keys=True, default=str)
        groups.setdefault(k, []).append(dict(r))
    varying = [
        key
        for key in keys
        if len({json.dumps(g[0]["values"].get(key), default=str) for g in groups.values()}) > 1
    ]
    out = []
    for g in groups.values():
        alg = tt.algorithm_of(g[0].get("law") or "?")
        rest = [f"{k}={g[0]['values'].get(k)}" for k in varying if k not in ("controller", "preset")]
        out.append((alg + (f" ({', '.join(rest)})" if rest else ""), g))
    return out


def table_quantities(table: tt.ThesisTable, case: int) -> list[tuple[str, str, str, str, int]]:
    """(column of campaign.csv, label, group, stat, case) of every number of a thesis table."""
    if table.kind == "inputs":
        return [(f"{g}_rms", f"{g} RMS [{tt.UNITS[g]}]", g, "rms", case) for g in table.groups]
    if table.tasks:
        return [
            (f"task{i + 1}_{g}_{s}", f"task {i + 1} {g} {s.upper()} [{tt.UNITS[g]}]", g, s, i)
            for i in range(len(table.cases))
            for g in table.groups
            for s in tt.TRACKING
        ]
    return [
        (f"{g}_{s}", f"{g} {s.upper()} [{tt.UNITS[g]}]", g, s, case)
        for g in table.groups
        for s in tt.TRACKING
    ]


def _matches(row: Mapping[str, Any], filt: Mapping[str, Any]) -> bool:
    for k, v in filt.items():
        have = row["values"][k] if k in row["values"] else row.get(k)  # a value, else the run's law/observer
        if have != v:
            return False
    return True


def _rank(items: Sequence[tuple[str, float]]) -> str:
    ok = [(n, v) for n, v in items if v is not None and math.isfinite(v)]
    return " < ".join(n for n, _ in sorted(ok, key=lambda x: x[1])) or "–"


# ------------------------------------------------------------------------------------------ plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_bars(title: str, quantities, groups, theirs, path: Path) -> str:
    """One panel per quantity: our mean with a std error bar per configuration, the thesis's bar beside."""
    plt = _plt()
    n = len(quantities)
    cols = min(n, 3)
    rws = math.ceil(n / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(4.2 * cols, 3.0 * rws), squeeze=False)
    x = np.arange(len(groups))
    for ax, (col, label, *_rest) in zip(axes.flat, quantities, strict=False):
        means = [_stats([r["metrics"].get(col) for r in g])["mean"] for _, g in groups]
        stds = [_stats([r["metrics"].get(col) for r in g])["std"] for _, g in groups]
        ax.bar(x - 0.2, means, 0.4, yerr=stds, capsize=3, label="ours (mean ± std)")
        ax.bar(
            x + 0.2,
            [theirs.get((name, col), math.nan) for name, _ in groups],
            0.4,
            label="thesis",
            hatch="//",
            alpha=0.7,
        )
        ax.set_xticks(x, [name for name, _ in groups], rotation=20, fontsize=7)
        ax.set_title(label, fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def plot_boxes(title: str, columns: Sequence[tuple[str, str]], groups, path: Path) -> str:
    """One panel per metric: a box over seeds per configuration (the points drawn over it)."""
    plt = _plt()
    n = len(columns)
    cols = min(n, 3)
    rws = math.ceil(n / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(4.2 * cols, 3.0 * rws), squeeze=False)
    for ax, (col, label) in zip(axes.flat, columns, strict=False):
        data = [
            [v for v in (r["metrics"].get(col) for r in g) if v is not None and math.isfinite(v)]
            for _, g in groups
        ]
        ax.boxplot([d or [math.nan] for d in data])
        for i, d in enumerate(data):
            ax.plot(np.full(len(d), i + 1.0), d, ".", ms=3, alpha=0.6)
        ax.set_xticks(np.arange(1, len(groups) + 1), [name for name, _ in groups], rotation=20, fontsize=7)
        ax.set_title(label, fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def plot_sweep(
    keys: Sequence[str], rows: Sequence[Mapping[str, Any]], metrics: Sequence[str], path: Path
) -> str:
    """The metrics over a sweep: one swept key -> mean ± std over seeds against the value; two -> a map of
    the mean per metric (values as labels: gains may be vectors)."""
    plt = _plt()
    done = [r for r in rows if r["status"] == "completed"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    axis = [list(dict.fromkeys(json.dumps(r["values"].get(k)) for r in done)) for k in keys]
    for ax, col in zip(axes.flat, metrics, strict=True):
        if len(keys) == 1:
            st = [
                _stats([r["metrics"].get(col) for r in done if json.dumps(r["values"].get(keys[0])) == v])
                for v in axis[0]
            ]
            ax.errorbar(
                np.arange(len(axis[0])),
                [s["mean"] for s in st],
                yerr=[s["std"] for s in st],
                marker="o",
                capsize=3,
            )
            ax.set_xticks(np.arange(len(axis[0])), axis[0], rotation=30, fontsize=6)
            ax.set_xlabel(keys[0], fontsize=7)
        else:
            grid = np.full((len(axis[0]), len(axis[1])), np.nan)
            for i, a in enumerate(axis[0]):
                for j, b in enumerate(axis[1]):
                    grid[i, j] = _stats(
                        [
                            r["metrics"].get(col)
                            for r in done
                            if json.dumps(r["values"].get(keys[0])) == a
                            and json.dumps(r["values"].get(keys[1])) == b
                        ]
                    )["mean"]
            im = ax.imshow(grid, origin="lower", aspect="auto")
            fig.colorbar(im, ax=ax)
            ax.set_yticks(np.arange(len(axis[0])), axis[0], fontsize=6)
            ax.set_xticks(np.arange(len(axis[1])), axis[1], rotation=30, fontsize=6)
            ax.set_ylabel(keys[0], fontsize=7)
            ax.set_xlabel(keys[1], fontsize=7)
        ax.set_title(col, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


# ------------------------------------------------------------------------------------------ report


def thesis_section(ref: str, filt: Mapping[str, Any], rows, keys, plots: Path, tag: str) -> list[str]:
    table, case = tt.parse_ref(ref)
    sel = [r for r in rows if _matches(r, filt)]
    groups = configs(sel, keys)
    qs = table_quantities(table, case)
    cap = f", case {table.cases[case]}" if table.cases[case] and not table.tasks else ""
    out = [f"## Table {table.number}: {table.caption}{cap}", ""]
    if filt:
        out += ["Runs: " + ", ".join(f"{k} = {v}" for k, v in filt.items()), ""]
    if not groups:
        return out + ["No completed run for this table.", ""]
    theirs = {
        (name, col): table.value(tt.algorithm_of(g[0].get("law") or "?"), grp, stat, c)
        for name, g in groups
        for col, _, grp, stat, c in qs
    }
    out += [
        "| law | quantity | ours: mean ± std (min–max) | n | thesis | ours / thesis |",
        "|---|---|---|---|---|---|",
    ]
    for name, g in groups:
        for col, label, *_ in qs:
            s = _stats([r["metrics"].get(col) for r in g])
            th = theirs[(name, col)]
            ratio = s["mean"] / th if th and math.isfinite(s["mean"]) else math.nan
            out.append(
                f"| {name} | {label} | {_fmt_stats(s)} | {s['n']} | {_g(th) if th is not None else '–'}"
                f" | {_g(ratio, 3)} |"
            )
    out += [
        "",
        "Ranking of the laws (best first):",
        "",
        "| quantity | ours | thesis | same order |",
        "|---|---|---|---|",
    ]
    for col, label, *_ in qs:
        ours = _rank([(n, _stats([r["metrics"].get(col) for r in g])["mean"]) for n, g in groups])
        thesis = _rank([(n, theirs[(n, col)]) for n, _ in groups])
        out.append(f"| {label} | {ours} | {thesis} | {'yes' if ours == thesis else 'no'} |")
    bars = plot_bars(
        f"Table {table.number}: ours (mean ± std over seeds) and the thesis's",
        qs,
        groups,
        theirs,
        plots / f"table_{tag}_bars.png",
    )
    boxes = plot_boxes(
        f"Table {table.number}: over seeds",
        [(c, lab) for c, lab, *_ in qs],
        groups,
        plots / f"table_{tag}_boxes.png",
    )
    return out + ["", f"![bars](plots/{bars})", "", f"![boxes](plots/{boxes})", ""]


def write_markdown(info, rows, keys, directory: Path) -> Path:
    plots = directory / "plots"
    plots.mkdir(exist_ok=True)
    done = [r for r in rows if r["status"] == "completed"]
    failed = [r for r in rows if r["status"] != "completed"]
    planned = info.get("planned")
    out = [f"# Campaign {info['name']}", ""]
    if info.get("description"):
        out += [info["description"], ""]
    out += [
        f"{len(done)} completed, {len(failed)} failed or unfinished"
        + (f", of {planned} planned" if planned else "")
        + f" runs ({sum(r['sim_s'] or 0 for r in done):g} "
        f"s of sim time). Every run: `campaign.csv`; metrics in SI units and radians.",
        "",
    ]
    if failed:
        out += ["| run | values | status | reason |", "|---|---|---|---|"]
        out += [f"| {r['run_id']} | {r['label']} | {r['status']} | {r['reason']} |" for r in failed]
        out.append("")
    groups = configs(rows, keys)
    if groups:
        present = [m for m in MAIN if any(m in r["metrics"] for r in done)]
        out += [
            "## Summary over seeds",
            "",
            "| configuration | n | " + " | ".join(present) + " |",
            "|---|---|" + "---|" * len(present),
        ]
        for name, g in groups:
            cells = [_fmt_stats(_stats([r["metrics"].get(m) for r in g])) for m in present]
            out.append(f"| {name} | {len(g)} | " + " | ".join(cells) + " |")
        box = plot_boxes("over seeds", [(m, m) for m in present], groups, plots / "summary_boxes.png")
        out += ["", f"![summary](plots/{box})", ""]
        swept = [
            k
            for k in keys
            if "." in k and k != "scenario" and len({json.dumps(r["values"].get(k)) for r in done}) > 1
        ]
        if 1 <= len(swept) <= 2:
            png = plot_sweep(swept, rows, [m for m in present[:4]], plots / "sweep.png")
            out += [f"## Sweep over {', '.join(swept)}", "", f"![sweep](plots/{png})", ""]
    for i, ref in enumerate(info.get("thesis") or []):
        tag = ref.replace(".", "_").replace("@", "_").replace(" ", "_").replace("/", "_") + f"_{i}"
        out += thesis_section(ref, (info.get("where") or {}).get(ref, {}), rows, keys, plots, tag)
    path = directory / "campaign.md"
    path.write_text("\n".join(out) + "\n")
    return path


def analyze_campaign(directory: str | Path, reanalyze: bool = False, out=None) -> Path:
    """Write campaign.csv and campaign.md (with plots) from the run directories; returns campaign.md."""
    directory = Path(directory)
    info, rows = collect(directory, reanalyze=reanalyze)
    keys = value_keys(info, rows)
    write_csv(rows, keys, directory / "campaign.csv")
    md = write_markdown(info, rows, keys, directory)
    if out is not None:
        print(f"campaign {info['name']}: {directory / 'campaign.csv'}, {md}", file=out)
    return md


def is_campaign_dir(path: str | Path) -> bool:
    from ops.campaign import PLAN, RUNS

    p = Path(path)
    return (
        p.is_dir()
        and (p / RUNS).is_dir()
        and ((p / PLAN).is_file() or any((p / RUNS).glob("*/campaign_run.json")))
    )


def main(argv: list[str] | None = None) -> int:
    """``ops analyze CAMPAIGN_DIR [--reanalyze]``."""
    p = argparse.ArgumentParser(prog="ops analyze", description="A campaign's table and report.")
    p.add_argument("directory", help="a campaign directory (the last line of `ops campaign`)")
    p.add_argument(
        "--reanalyze", action="store_true", help="recompute every run's metrics.json from its MCAP"
    )
    args = p.parse_args(argv)
    try:
        analyze_campaign(args.directory, reanalyze=args.reanalyze, out=sys.stderr)
    except ValueError as exc:
        print(f"ops analyze: {exc}", file=sys.stderr)
        return 2
    print(args.directory)
    return 0
