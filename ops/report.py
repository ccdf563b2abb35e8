"""The run report: PNG plots (matplotlib Agg), a Markdown page, the terminal summary, and the side-by-side
comparison of runs in the layout of the thesis's Tables 6.7/6.8 (optionally with the thesis's numbers beside).

Everything here is computed from an `ops.analysis.RunLog` and its metrics; angles are shown in degrees.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ops import analysis as an
from ops import thesis_tables as tt

AXES = ("x", "y", "z")
EULER = ("phi", "theta", "psi")


def _t(msgs: list[dict], t0: int) -> np.ndarray:
    return (an._stamps(msgs) - t0) * 1e-9


def _lines(ax, t, y, labels, style="-", ylabel=""):
    """One line per column of `y` (labelled when `labels` is given; unlabelled lines continue the colours)."""
    if not len(t):
        return
    y = np.asarray(y, float).reshape(len(t), -1)
    for i in range(y.shape[1]):
        ax.plot(t, y[:, i], style, lw=1.0, label=labels[i] if labels else None)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if labels:
        ax.legend(fontsize=6, ncol=min(len(labels), 8), loc="upper right")


def _euler_deg(quaternion: np.ndarray) -> np.ndarray:
    """Euler angles in degrees, unwrapped along time for display."""
    return np.degrees(np.unwrap(an.euler_zyx(quaternion), axis=0))


_windows: list[tuple[float, float | None, str]] = []
"""The fault windows (start s, end s or None = to the end, kind) of the report being written: `write_report`
sets them, `_save` shades them on every axis of every plot."""


def fault_windows(log: an.RunLog, t0: int) -> list[tuple[float, float | None, str]]:
    """(start, end, kind) of each scripted fault from its ``ops/events`` announcement (sim seconds)."""
    out = []
    for m in log.get(an.EVENTS):
        if m.get("kind") != "fault":
            continue
        try:
            f = json.loads(m.get("text") or "{}")
        except ValueError:
            continue
        if f.get("phase", "start") != "start":
            continue
        at, dur = float(f.get("at_s", 0.0)), float(f.get("duration_s", 0.0))
        out.append((at, at + dur if dur > 0 else None, str(f.get("kind", "fault"))))
    return out


def _shade(fig) -> None:
    for ax in fig.axes:
        lo, hi = ax.get_xlim()
        for i, (a, b, kind) in enumerate(_windows):
            ax.axvspan(
                a,
                hi if b is None else b,
                color="tab:red",
                alpha=0.12,
                lw=0,
                label=f"fault: {kind}" if ax is fig.axes[0] and i < 6 else None,
            )
        ax.set_xlim(lo, hi)


def _save(fig, path: Path) -> str:
    if _windows:
        _shade(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def plot_states(truth, tel, t0, path: Path) -> str:
    """Truth (solid) against the controller's reference (dashed): position, Euler angles, joints."""
    fig, axs = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    tt_, tr = _t(truth, t0), _t(tel, t0)
    if truth:
        _lines(axs[0], tt_, an._stack(truth, "position"), list(AXES), "-", "position [m]")
        _lines(
            axs[1],
            tt_,
            _euler_deg(an._stack(truth, "quaternion")),
            list(EULER),
            "-",
            "orientation [deg]",
        )
        _lines(
            axs[2],
            tt_,
            np.degrees(an._stack(truth, "q")),
            [f"q{i + 1}" for i in range(8)],
            "-",
            "joints [deg]",
        )
    if tel:
        for ax in axs:
            ax.set_prop_cycle(None)
        _lines(axs[0], tr, an._stack(tel, "position_d"), [], "--", "position [m]")
        _lines(
            axs[1],
            tr,
            _euler_deg(an._stack(tel, "quaternion_d")),
            [],
            "--",
            "orientation [deg]",
        )
        _lines(axs[2], tr, np.degrees(an._stack(tel, "q_d")), [], "--", "joints [deg]")
    axs[0].set_title("states (solid) and references (dashed)")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_errors(errors: dict, t: np.ndarray, path: Path) -> str:
    fig, axs = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    _lines(axs[0], t, errors["position"], list(AXES), ylabel="position error [m]")
    _lines(axs[1], t, np.degrees(errors["orientation"]), list(EULER), ylabel="orientation error [deg]")
    _lines(
        axs[2], t, np.degrees(errors["joints"]), [f"q{i + 1}" for i in range(8)], ylabel="joint error [deg]"
    )
    axs[0].set_title("tracking errors (truth - reference)")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_inputs(desired, truth, t0, path: Path) -> str:
    fig, axs = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    if desired:
        thr = an._stack(desired, "thrust")
        _lines(
            axs[0],
            _t(desired, t0),
            thr,
            [f"f{i + 1}" for i in range(thr.shape[1])],
            ylabel="desired thrust [N]",
        )
        _lines(
            axs[2],
            _t(desired, t0),
            an._stack(desired, "joint_torque"),
            [f"tau{i + 1}" for i in range(8)],
            ylabel="joint torque [Nm]",
        )
    if truth and truth[0].get("thrust"):
        thr = an._stack(truth, "thrust")
        _lines(axs[1], _t(truth, t0), thr, [], ylabel="actual thrust [N]")
    axs[0].set_title("thruster forces and joint torques")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_sliding(tel, t0, path: Path) -> str:
    fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    if tel:
        s = an._stack(tel, "sigma")
        t = _t(tel, t0)
        _lines(axs[0], t, s[:, :6], ["u", "v", "w", "p", "q", "r"], ylabel="sigma, base")
        _lines(axs[1], t, s[:, 6:], [f"q{i + 1}" for i in range(s.shape[1] - 6)], ylabel="sigma, joints")
    axs[0].set_title("sliding variables")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_gains(tel, t0, path: Path) -> str | None:
    if not tel or not tel[0].get("k1"):
        return None
    fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    t = _t(tel, t0)
    for ax, name in zip(axs, ("k1", "k2"), strict=True):
        k = an._stack(tel, name)
        _lines(ax, t, k, [f"{name}[{i}]" for i in range(k.shape[1])], ylabel=name)
    axs[0].set_title("adaptive gains")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_timing(tel, t0, path: Path) -> str:
    fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    if tel:
        t = _t(tel, t0)
        axs[0].plot(t, [m.get("compute_ns", 0) * 1e-6 for m in tel], lw=0.8, label="compute")
        axs[0].plot(t, [m.get("budget_ns", 0) * 1e-6 for m in tel], "--", lw=0.8, label="budget")
        axs[0].set_ylabel("controller [ms]")
        axs[0].legend(fontsize=7)
        names = sorted({k for m in tel for k in (m.get("input_age_ns") or {})})
        for k in names:
            axs[1].plot(
                t, [(m.get("input_age_ns") or {}).get(k, math.nan) * 1e-6 for m in tel], lw=0.8, label=k
            )
        axs[1].set_ylabel("input age [ms]")
        if names:
            axs[1].legend(fontsize=7)
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].set_title("timing")
    axs[-1].set_xlabel("time [s]")
    return _save(fig, path)


def _fmt(x, digits=4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}"


def _scenario_lines(sc: dict, prefix: str) -> list[str]:
    """The run's scenario as the recorder noted it (name, mode, seed, command delay): one line, or none."""
    if not sc:
        return []
    delay = str(sc.get("command_delay_ticks", "0"))
    return [
        f"{prefix}scenario `{sc.get('name', '?')}`, {sc.get('mode', '?')}, seed {sc.get('seed', '?')}"
        + ("" if delay in ("0", "") else f", **command delay {delay} tick(s)** (not the thesis's loop)")
    ]


def _group_rows(metrics: dict) -> list[tuple[str, dict]]:
    tr = metrics["tracking"]
    rows = [(g.capitalize(), tr[g]) for g in ("position", "orientation", "joints")]
    for i, task in enumerate(tr.get("tasks", [])):
        rows += [(f"Task {i + 1} {g}", v) for g, v in task.items()]
    return rows


def _shown(group: dict) -> tuple[float, float, str]:
    """(rmse, max, unit) with angles in degrees."""
    if group.get("unit") == "rad":
        return group["rmse_deg"], group["max_deg"], "deg"
    return group["rmse"], group["max"], group.get("unit", "")


def _health_lines(metrics: dict, prefix: str) -> list[str]:
    """The run's status (ops.analysis.health) and each finding with its first instant."""
    h = metrics.get("health")
    if not h:
        return []
    if h["status"] == "completed":
        return [f"{prefix}status: completed (no divergence, volume exit, saturation or refused input)"]
    return [f"{prefix}status: **DEGRADED**"] + [f"{prefix}{f['text']}" for f in h["findings"]]


def _damage_lines(src: dict, prefix: str) -> list[str]:
    """What of the log could not be read: damaged parts (with their time ranges), headerless messages."""
    out = []
    for d in src.get("damage") or []:
        span = "?" if d["from_s"] is None else f"{d['from_s']:.2f}"
        span += " - " + ("?" if d["to_s"] is None else f"{d['to_s']:.2f}")
        out.append(
            f"{prefix}**damaged log**: {d['bytes']} bytes at offset {d['offset']} skipped "
            f"(log time {span} s lost): {d['reason']}"
        )
    lost = {k: src.get(k) or 0 for k in ("decode_errors", "orphans", "foreign")}
    if any(lost.values()):
        out.append(
            f"{prefix}messages left out: {lost['decode_errors']} not JSON or without a header, "
            f"{lost['orphans']} whose channel was lost, {lost['foreign']} on foreign topics"
        )
    return out


def terminal_summary(metrics: dict, title: str = "") -> str:
    """The table printed by ``ops analyze``."""
    src, run = metrics["source"], metrics["run"]
    state = "complete" if src["complete"] else f"TRUNCATED ({src['stop_reason']})"
    out = [
        f"== {title or src['mcap']}",
        f"   law {run['law'] or '-'}, observer {run['observer'] or '-'}, "
        f"{src['messages_read']} messages read "
        f"({state}), {run['duration_s']:.2f} s, {metrics['integrity']['matched_samples']} matched samples",
        *_scenario_lines(run.get("scenario") or {}, "   "),
        *_damage_lines(src, "   "),
        *_health_lines(metrics, "   "),
        f"   {'group':<22}{'RMSE':>12}{'max error':>12}  unit",
    ]
    for name, g in _group_rows(metrics):
        r, m, unit = _shown(g)
        out.append(f"   {name:<22}{_fmt(r):>12}{_fmt(m):>12}  {unit}")
    for name, g in metrics["inputs"].items():
        out.append(f"   RMS {name:<18}{_fmt(g['rms']):>12}{'':>12}  {g['unit']}")
    tm = metrics["timing"]
    if tm:
        c = tm["compute_ms"]
        out.append(
            f"   compute p50/p99/max {_fmt(c['p50'], 3)}/{_fmt(c['p99'], 3)}/{_fmt(c['max'], 3)} ms, "
            f"deadline misses {tm['deadline_misses']}, ticks skipped {tm['ticks_skipped']}"
        )
    mo = metrics["integrity"].get("mocap")
    if mo:
        out.append(
            f"   mocap valid {mo['valid']}/{mo['frames']} ({100 * mo['valid_fraction']:.1f} %), "
            f"longest outage {mo['longest_outage_frames']} frames"
        )
    gaps = {k: v["seq_gaps"] for k, v in metrics["integrity"]["topics"].items() if v["seq_gaps"]}
    out.append(f"   sequence gaps: {gaps or 'none'}")
    return "\n".join(out)


def write_report(log: an.RunLog, metrics: dict, out_dir: str | Path) -> Path:
    """RUN/report/report.md and its PNGs; returns the Markdown path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = an.start_ns(log)
    truth_all, tel_all = an._by_tick(log.get(an.TRUTH)), an._by_tick(log.get(an.TELEMETRY))
    truth, tel = an.usable(*an.match(truth_all, tel_all, metrics["integrity"].get("match", "auto"))[:2])
    errors = an.tracking_errors(truth, tel)
    windows = fault_windows(log, t0)
    _windows[:] = windows
    try:
        figures = _figures(log, truth_all, tel_all, errors, tel, t0, out)
    finally:
        _windows.clear()
    run, src = metrics["run"], metrics["source"]
    fault_lines = [
        f"- fault `{k}` from {a:g} s"
        + (f" to {b:g} s" if b is not None else " to the end")
        + " (shaded on the plots)"
        for a, b, k in windows
    ]
    return _write_markdown(log, metrics, out, figures, run, src, fault_lines)


def _figures(log, truth_all, tel_all, errors, tel, t0, out):
    return [
        ("States and references", plot_states(truth_all, tel_all, t0, out / "states.png")),
        ("Tracking errors", plot_errors(errors, _t(tel, t0), out / "errors.png")),
        (
            "Thrust and torque",
            plot_inputs(an._by_tick(log.get(an.DESIRED)), truth_all, t0, out / "inputs.png"),
        ),
        ("Sliding variables", plot_sliding(tel_all, t0, out / "sigma.png")),
        ("Adaptive gains", plot_gains(tel_all, t0, out / "gains.png")),
        ("Timing", plot_timing(tel_all, t0, out / "timing.png")),
    ]


def _write_markdown(log, metrics, out, figures, run, src, fault_lines) -> Path:
    lines = [
        f"# Run report: {run['run_id'] or Path(src['mcap']).stem}",
        "",
        f"- log: `{src['mcap']}`, {src['messages_read']} messages read, "
        + ("complete" if src["complete"] else f"**truncated** ({src['stop_reason']})"),
        f"- law `{run['law']}`, observer `{run['observer']}`, period {_fmt(run['period_s'], 4)} s, "
        f"duration {run['duration_s']:.2f} s",
        *_scenario_lines(run.get("scenario") or {}, "- "),
        *_damage_lines(src, "- "),
        *_health_lines(metrics, "- "),
        *fault_lines,
        "",
        "RMSE = sqrt(mean(e^2)) over all samples and all components of the group; maximum error = max |e|; "
        "e = truth - controller reference; angles are zyx Euler angles, wrapped.",
        "",
        "| group | RMSE | maximum error | unit |",
        "|---|---|---|---|",
    ]
    for name, g in _group_rows(metrics):
        r, m, unit = _shown(g)
        lines.append(f"| {name} | {_fmt(r)} | {_fmt(m)} | {unit} |")
    lines += ["", "| input | RMS | unit |", "|---|---|---|"]
    lines += [f"| {k} | {_fmt(v['rms'])} | {v['unit']} |" for k, v in metrics["inputs"].items()]
    tm = metrics["timing"]
    if tm:
        c = tm["compute_ms"]
        lines += [
            "",
            "## Timing and data integrity",
            "",
            f"- controller compute p50 {_fmt(c['p50'], 3)} ms, p99 {_fmt(c['p99'], 3)} ms, "
            f"max {_fmt(c['max'], 3)} ms (budget {_fmt(tm['budget_ms'], 3)} ms); deadline misses "
            f"{tm['deadline_misses']}, ticks skipped {tm['ticks_skipped']}, "
            f"stale inputs {tm['stale_inputs']}",
        ]
        for k, a in tm["input_age_ms"].items():
            lines.append(
                f"- input age `{k}`: p50 {_fmt(a['p50'], 3)} ms, p99 {_fmt(a['p99'], 3)} ms, "
                f"max {_fmt(a['max'], 3)} ms"
            )
    integ = metrics["integrity"]
    if "mocap" in integ:
        mo = integ["mocap"]
        lines.append(
            f"- mocap: {mo['valid']}/{mo['frames']} frames valid, reasons {mo['reasons']}, "
            f"longest outage {mo['longest_outage_frames']} frames"
        )
    lines += ["", "| topic | messages | seq gaps | missing ticks |", "|---|---|---|---|"]
    lines += [
        f"| `{k}` | {v['messages']} | {v['seq_gaps']} | {v.get('missing_ticks', '-')} |"
        for k, v in integ["topics"].items()
    ]
    lines.append("")
    for title, name in figures:
        if name:
            lines += [f"## {title}", "", f"![{title}]({name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def run_label(metrics: dict, run) -> str:
    return f"{tt.algorithm_of(metrics['run']['law'] or '?')} ({Path(str(run)).resolve().name})"


def _conv(x, unit: str, angles: str):
    if x is None or unit != "rad" or angles == "rad":
        return x
    return math.degrees(x)


def comparison_markdown(
    results: list[tuple[str, dict]], refs: list[tuple[tt.ThesisTable, int]], angles: str = "deg"
) -> str:
    """Runs side by side in the layout of Tables 6.7 (tracking) and 6.8 (inputs), with the thesis's numbers of
    the first tracking and the first inputs table in `refs` beside ours (`angles`: unit of angle rows)."""
    track = next(((t, c) for t, c in refs if t.kind == "tracking"), None)
    inp = next(((t, c) for t, c in refs if t.kind == "inputs"), None)
    hdr = "| Algorithm | | RMSE | Maximum error |"
    if track:
        cap = f" {track[0].cases[track[1]]}" if track[0].cases[track[1]] and not track[0].tasks else ""
        ref = f"Table {track[0].number}{cap}"
        hdr = f"| Algorithm | | RMSE | {ref} | Maximum error | {ref} |"
    out = [
        "Tracking (layout of Table 6.7); position in m, angles in "
        + angles
        + ("; thesis values read as rad" if track else ""),
        "",
        hdr,
        "|" + "---|" * (hdr.count("|") - 1),
    ]
    for label, m in results:
        alg = tt.algorithm_of(m["run"]["law"] or "?")
        rows = [(g, g, m["tracking"][g], 0) for g in ("position", "orientation", "joints")]
        if track and track[0].tasks:
            rows = [
                (f"{g} (task {i + 1})", g, v, i)
                for i, task in enumerate(m["tracking"].get("tasks", []))
                for g, v in task.items()
            ]
        for name, g, v, case in rows:
            u = v.get("unit", "")
            cells = [label, name.capitalize(), _fmt(_conv(v["rmse"], u, angles))]
            if track:
                c = case if track[0].tasks else track[1]
                cells.append(_fmt(_conv(track[0].value(alg, g, "rmse", c), tt.UNITS.get(g, ""), angles)))
            cells.append(_fmt(_conv(v["max"], u, angles)))
            if track:
                cells.append(_fmt(_conv(track[0].value(alg, g, "max", c), tt.UNITS.get(g, ""), angles)))
            out.append("| " + " | ".join(cells) + " |")
            label = ""
    cols = [
        ("thrust", "tau_thr [N]"),
        ("thrust_rate", "dtau_thr/dt [N/s]"),
        ("joint_torque", "tau_q [Nm]"),
        ("joint_torque_rate", "dtau_q/dt [Nm/s]"),
    ]
    hdr = ["Algorithm"]
    for _, name in cols:
        hdr += [name] + ([f"Table {inp[0].number}"] if inp else [])
    out += [
        "",
        "Control inputs, RMS (layout of Table 6.8)",
        "",
        "| " + " | ".join(hdr) + " |",
        "|" + "---|" * len(hdr),
    ]
    for label, m in results:
        alg = tt.algorithm_of(m["run"]["law"] or "?")
        cells = [label]
        for key, _ in cols:
            cells.append(_fmt(m["inputs"].get(key, {}).get("rms")))
            if inp:
                cells.append(_fmt(inp[0].value(alg, key, "rms", inp[1])))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
