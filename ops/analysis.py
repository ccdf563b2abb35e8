"""Metrics of a run from its MCAP log alone (thesis Tables 5.2-5.10, 6.5-6.8, 7.6-7.13).

Definitions, stated once (docs/analysis.md repeats them):

- **Tracking error** of a group (position [m], orientation [rad], joints [rad]) is truth (``plant/truth``)
  minus the controller's reference (``controller/telemetry``: ``position_d``, ``quaternion_d``, ``q_d``),
  matched by tick in lockstep, by nearest stamp otherwise. Orientation errors are differences of the zyx
  Euler angles (phi, theta, psi), R = Rz(psi) Ry(theta) Rx(phi) (thesis Section 2.2), wrapped to [-pi, pi).
- **RMSE** of a group = sqrt(mean(e**2)) over *all samples and all components* of the group;
  **maximum error** = max |e| over all samples and components.
- **RMS** of tau_thr (``controller/desired`` ``thrust``, N) and tau_q (``joint_torque``, Nm) likewise over all
  samples and components; tau_dot by finite differences between consecutive samples over their stamp interval
  (the tick period in lockstep).
- SRMTP task errors (Chapter 7, Tables 7.6/7.12) are computed from truth: the front end (front tip of link 9)
  and back end (back tip of link 1) from the logged link poses of ``plant/truth`` and the plant's link
  lengths, against the task set-points the controller derives from its reference configuration
  (``position_d``, ``quaternion_d``, ``q_d``) with its own model (``vehicle.end_poses``); position truth minus
  set-point (inertial), orientation as the tracking errors (zyx Euler differences, wrapped). Task set (2.13)
  front and back pose, or (7.29) centre-link pose and front/back pitch and yaw, from the run's resolved
  scenario (``scenario.json`` beside the MCAP). The controller's own estimated ``task_error`` (EKF state, log3
  error) is kept as ``tracking.tasks_estimated``; without a scenario it is all there is (``tasks_source``).

Reading copes with a log whose writer was killed (no summary, a torn last chunk) and with damage: records
are read in order by `ops.mcapfile.scan` (CRCs checked); a damaged chunk is skipped, reading goes on after it,
and the lost log-time ranges are reported (``integrity.damage``). Angles are radians in the code; the metrics'
``*_deg`` fields are for reports.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np
from scipy.spatial.transform import Rotation

from vehicle.so3 import euler_zyx_of_quaternions as euler_zyx

TRUTH, TELEMETRY, DESIRED = "plant/truth", "controller/telemetry", "controller/desired"
MOCAP, DRIVER, CLOCK, EVENTS = "mocap/pose", "driver/command", "clock", "ops/events"
DERIVED_PREFIX = "foxglove/"
"""Channels the recorder derives for viewers (ops.foxglove); `read_mcap` leaves them out of `topics`."""


@dataclass
class RunLog:
    """Decoded contents of one MCAP: ``topics[suffix]`` holds the messages (dicts) of ``aiauv/<run>/<suffix>``
    (MCAP topic ``/<suffix>``) in file order; `run_id` from the metadata ``recorder.run``."""

    path: Path
    run_id: str = ""
    topics: dict[str, list[dict]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    messages_read: int = 0
    decode_errors: int = 0
    """Messages left out: not JSON, or no ``header`` with integer ``stamp_ns`` and ``seq``."""
    complete: bool = False
    stop_reason: str = ""
    damage: list[dict] = field(default_factory=list)
    """Damaged parts skipped (ops.mcapfile.Damage): offset, bytes, reason, from_s/to_s (log time from the
    first message; None when unknown)."""
    orphans: int = 0
    """Messages whose channel record was lost with a damaged chunk."""
    foreign: int = 0
    """Messages on topics outside ``aiauv/<run>/``."""

    def get(self, suffix: str) -> list[dict]:
        return self.topics.get(suffix, [])


def _split_topic(topic: str) -> tuple[str, str]:
    from ops.recorder import split_topic  # one naming rule: /<suffix>, or aiauv/<run>/<suffix> in old logs

    return split_topic(topic)


def _ours(topic: str) -> bool:
    """A topic of this rig's log: ``/<bus suffix>`` (or ``aiauv/<run>/<suffix>`` in older logs), or a channel
    the recorder derives (``/foxglove/...``)."""
    from bus.messages import TOPICS

    run_id, suffix = _split_topic(topic)
    return bool(run_id) or suffix in TOPICS or suffix.startswith(DERIVED_PREFIX)


def _has_header(msg) -> bool:
    h = msg.get("header") if isinstance(msg, dict) else None
    return (
        isinstance(h, dict)
        and isinstance(h.get("stamp_ns"), int)
        and isinstance(h.get("seq"), int)
        and isinstance(h.get("source", ""), str)
    )


def read_mcap(path: str | Path) -> RunLog:
    """Read every message of an MCAP file in order, without seeking (works on a killed writer's file), with
    `ops.mcapfile.scan`: CRCs checked, damaged chunks skipped (``damage``: their log-time ranges, seconds
    from the first message). A message that is not JSON or has no ``header`` (stamp_ns, seq) is counted in
    ``decode_errors`` and left out. ValueError (`ops.mcapfile.McapFileError`) naming the file when it is
    missing, not MCAP, foreign (no topic of the rig's bus) or holds no readable message."""
    from ops import mcapfile

    path = Path(path)
    found = mcapfile.scan(path)
    log = RunLog(path=path)
    decoder = msgspec.json.Decoder()
    topics = {ch.topic for ch in found.channels.values()}
    ours = {t for t in topics if _ours(t)}
    if found.messages and not ours and found.orphans < len(found.messages):
        shown = ", ".join(sorted(topics)[:5]) or "none"
        raise mcapfile.McapFileError(
            f"{str(path)!r} is not a log of this rig: no topic of the rig's bus (its topics: {shown})"
        )
    for channel, record in found.messages:
        if channel is None:
            log.orphans += 1
            continue
        run_id, suffix = _split_topic(channel.topic)
        if suffix.startswith(DERIVED_PREFIX):
            continue
        if not _ours(channel.topic):
            log.foreign += 1
            continue
        log.run_id = log.run_id or run_id
        try:
            msg = decoder.decode(record.data)
        except msgspec.DecodeError:
            msg = None
        if not _has_header(msg):
            log.decode_errors += 1
            continue
        log.topics.setdefault(suffix, []).append(msg)
        log.messages_read += 1
    log.metadata = found.metadata
    log.complete = found.complete
    first = min((m.log_time for _, m in found.messages), default=0)
    log.damage = [
        {
            "offset": d.offset,
            "bytes": d.length,
            "reason": d.reason,
            "from_s": None if d.start_ns is None else max(0.0, (d.start_ns - first) / 1e9),
            "to_s": None if d.end_ns is None else max(0.0, (d.end_ns - first) / 1e9),
        }
        for d in found.damage
    ]
    if not found.complete:
        log.stop_reason = (
            "torn last record (the writer was stopped mid-file)" if found.torn_tail else "no footer"
        )
    if log.messages_read == 0:
        why = f"{log.decode_errors} without a readable header" if log.decode_errors else "none at all"
        if found.damage:
            why += f", {len(found.damage)} damaged part(s)"
        raise mcapfile.McapFileError(f"{str(path)!r}: no readable message of this rig ({why})")
    if not log.run_id:
        log.run_id = log.metadata.get("recorder.run", {}).get("run_id", "")
    return log


# ---------------------------------------------------------------- numeric helpers


def rmse(e: np.ndarray) -> float:
    """sqrt(mean(e**2)) over all samples and all components."""
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def max_abs(e: np.ndarray) -> float:
    e = np.asarray(e, dtype=float)
    return float(np.max(np.abs(e))) if e.size else math.nan


rms = rmse


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def finite_rate(values: np.ndarray, stamps_s: np.ndarray) -> np.ndarray:
    """Finite differences (x[k+1] - x[k]) / (t[k+1] - t[k]); pairs with a non-positive interval left out."""
    values, stamps_s = np.asarray(values, dtype=float), np.asarray(stamps_s, dtype=float)
    if len(values) < 2:
        return np.empty((0,) + values.shape[1:])
    dt = np.diff(stamps_s)
    ok = dt > 0
    return np.diff(values, axis=0)[ok] / dt[ok].reshape((-1,) + (1,) * (values.ndim - 1))


def _stack(msgs: list[dict], name: str) -> np.ndarray:
    return np.asarray([m[name] for m in msgs], dtype=float)


def _stamps(msgs: list[dict]) -> np.ndarray:
    return np.asarray([m["header"]["stamp_ns"] for m in msgs], dtype=np.int64)


def _by_tick(msgs: list[dict]) -> list[dict]:
    """Messages sorted by tick, one per tick (the first received)."""
    seen: dict[int, dict] = {}
    for m in msgs:
        seen.setdefault(int(m["tick"]), m)
    return [seen[k] for k in sorted(seen)]


def match(truth: list[dict], telemetry: list[dict], how: str = "auto") -> tuple[list[dict], list[dict], str]:
    """Pairs (truth, telemetry) of the same instant: by tick ("tick"), by nearest stamp ("stamp"), or "auto":
    by tick when the matched stamps agree (lockstep), else by stamp (real time: per-publisher tick counts)."""
    if how not in ("auto", "tick", "stamp"):
        raise ValueError(f"match method {how!r} is not one of auto, tick, stamp")
    truth, telemetry = _by_tick(truth), _by_tick(telemetry)
    if not truth or not telemetry:
        return [], [], how
    if how in ("auto", "tick"):
        index = {int(m["tick"]): m for m in truth}
        pairs = [(index[int(c["tick"])], c) for c in telemetry if int(c["tick"]) in index]
        agree = pairs and all(a["header"]["stamp_ns"] == b["header"]["stamp_ns"] for a, b in pairs)
        if how == "tick" or agree:
            return [a for a, _ in pairs], [b for _, b in pairs], "tick"
    ts = _stamps(truth)
    order = np.argsort(ts, kind="stable")
    ts = ts[order]
    tc = _stamps(telemetry)
    j = np.clip(np.searchsorted(ts, tc), 1, len(ts) - 1) if len(ts) > 1 else np.zeros(len(tc), int)
    if len(ts) > 1:
        j = np.where(np.abs(ts[j - 1] - tc) <= np.abs(ts[j] - tc), j - 1, j)
    return [truth[order[i]] for i in j], telemetry, "stamp"


def _group(e: np.ndarray, unit: str, angle: bool = False) -> dict:
    out = {"rmse": rmse(e), "max": max_abs(e), "samples": int(e.shape[0]) if e.ndim else 0, "unit": unit}
    if angle:
        out["rmse_deg"], out["max_deg"] = math.degrees(out["rmse"]), math.degrees(out["max"])
    return out


def _percentiles(x: np.ndarray, scale: float) -> dict:
    if not len(x):
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    p50, p99 = np.percentile(x, [50, 99])
    return {"p50": float(p50) * scale, "p99": float(p99) * scale, "max": float(np.max(x)) * scale}


def _counter_total(x: list[int]) -> int:
    """A per-tick count reported as a running counter (non-decreasing) or per tick: its total over the run."""
    if not x:
        return 0
    a = np.asarray(x)
    return int(a[-1]) if np.all(np.diff(a) >= 0) else int(a.sum())


def _seq_gaps(msgs: list[dict]) -> tuple[int, int]:
    """(missing sequence numbers, out-of-order or repeated ones), per publishing source."""
    by_source: dict[str, list[int]] = {}
    for m in msgs:
        h = m.get("header", {})
        by_source.setdefault(h.get("source", ""), []).append(int(h.get("seq", 0)))
    gaps = disorder = 0
    for seqs in by_source.values():
        d = np.diff(np.asarray(seqs))
        gaps += int(np.sum(d[d > 1] - 1))
        disorder += int(np.sum(d <= 0))
    return gaps, disorder


def period_s(log: RunLog) -> float:
    """The tick period: from ``clock`` (sim_ns against tick), else the median stamp step per tick of truth."""
    for suffix, stamp in ((CLOCK, lambda m: m["sim_ns"]), (TRUTH, lambda m: m["header"]["stamp_ns"])):
        msgs = _by_tick(log.get(suffix))
        if len(msgs) >= 2:
            ticks = np.asarray([m["tick"] for m in msgs], float)
            ns = np.asarray([stamp(m) for m in msgs], float)
            ratio = np.diff(ns) / np.diff(ticks)
            if np.all(np.isfinite(ratio)) and np.median(ratio) > 0:
                return float(np.median(ratio)) * 1e-9
    return math.nan


def _in_window(msgs: list[dict], t0_ns: int, window: tuple[float, float] | None) -> list[dict]:
    if window is None:
        return msgs
    lo, hi = t0_ns + int(window[0] * 1e9), t0_ns + int(window[1] * 1e9)
    return [m for m in msgs if lo <= m["header"]["stamp_ns"] <= hi]


def start_ns(log: RunLog) -> int:
    """The first stamp of the run (clock, else truth, else any topic): time zero of plots and windows."""
    for suffix in (CLOCK, TRUTH, TELEMETRY, DESIRED):
        if log.get(suffix):
            return int(min(_stamps(log.get(suffix))))
    return 0


def usable(truth: list[dict], telemetry: list[dict]) -> tuple[list[dict], list[dict]]:
    """The matched pairs whose quaternions are usable (a zero quaternion, e.g. a reference not yet set, has
    no orientation)."""
    ok = [
        i
        for i, (a, b) in enumerate(zip(truth, telemetry, strict=True))
        if np.linalg.norm(a["quaternion"]) > 0.5 and np.linalg.norm(b["quaternion_d"]) > 0.5
    ]
    return [truth[i] for i in ok], [telemetry[i] for i in ok]


def tracking_errors(truth: list[dict], telemetry: list[dict]) -> dict[str, np.ndarray]:
    """Error arrays (N, k) per group from matched (truth, telemetry) lists: position, orientation, joints."""
    if not truth:
        return {"position": np.empty((0, 3)), "orientation": np.empty((0, 3)), "joints": np.empty((0, 8))}
    ori = euler_zyx(_stack(truth, "quaternion")) - euler_zyx(_stack(telemetry, "quaternion_d"))
    return {
        "position": _stack(truth, "position") - _stack(telemetry, "position_d"),
        "orientation": wrap(ori),
        "joints": _stack(truth, "q") - _stack(telemetry, "q_d"),
    }


def _task_groups(telemetry: list[dict]) -> list[dict]:
    rows = [m.get("task_error") or [] for m in telemetry]
    n_tasks = max((len(r) for r in rows), default=0)
    tasks = []
    for i in range(n_tasks):
        e = [r[i] for r in rows if len(r) > i]
        widths = {len(x) for x in e}
        if len(widths) != 1:
            raise ValueError(
                f"controller/telemetry task_error[{i}] changes length during the run: {sorted(widths)}"
            )
        e = np.asarray(e, dtype=float)
        if e.shape[1] == 6:
            tasks.append(
                {"position": _group(e[:, :3], "m"), "orientation": _group(wrap(e[:, 3:]), "rad", True)}
            )
        else:
            tasks.append({"error": _group(e, "task units")})
    return tasks


def task_setup(log: RunLog, scenario: dict | None = None) -> dict | None:
    """What the truth task errors need, from `scenario` (a resolved scenario mapping) or else the run's
    ``scenario.json`` beside the MCAP: {"tasks", "model", "base_link", "plant_model"}; None when neither
    exists or the run did not use SRMTP (``controller.reference`` != "srmtp")."""
    if scenario is None:
        path = Path(log.path).parent / "scenario.json"
        if not path.is_file():
            return None
        try:
            scenario = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable scenario ({exc})") from None
    ctrl, veh = scenario.get("controller", {}), scenario.get("vehicle", {})
    if ctrl.get("reference") != "srmtp":
        return None
    model = veh.get("model", "eelume_2020")
    return {
        "tasks": ctrl.get("tasks", "front_back_pose"),
        "model": model,
        "base_link": int(veh.get("base_link", 5)),
        "plant_model": veh.get("plant_model") or model,
    }


def _rotations(quaternions: np.ndarray) -> np.ndarray:
    """(N, 4) [x, y, z, w] -> (N, 3, 3) body -> inertial."""
    return Rotation.from_quat(np.asarray(quaternions, dtype=float)).as_matrix()


def _euler_of(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 3) zyx Euler angles [phi, theta, psi] (the same convention as euler_zyx)."""
    return euler_zyx(Rotation.from_matrix(R).as_quat())


def truth_task_errors(truth: list[dict], telemetry: list[dict], setup: dict) -> list[dict[str, np.ndarray]]:
    """Per task, the (N, k) error arrays {"position", "orientation"} of the matched samples, from truth.

    Truth: link 9's centre + R_9 [l_9/2, 0, 0] (front end), link 1's centre - R_1 [l_1/2, 0, 0] (back end),
    link 5 (centre link), from ``link_position``/``link_quaternion`` and the *plant's* link lengths.
    Set-points: the same points of the reference configuration [position_d, quaternion_d, q_d] in the
    *controller's* model (its base link), as controller.core derives the task set-points (vehicle.end_poses);
    the poses relative to the base are computed once per q_d. Tasks "front_back_pose" (2.13): [front pose,
    back pose]; "centre_pitch_yaw" (7.29): [centre pose, front pitch/yaw, back pitch/yaw] (orientation =
    [theta, psi])."""
    import vehicle

    if not truth:
        return []
    plant = vehicle.by_name(setup["plant_model"], setup["base_link"])
    model = vehicle.build(vehicle.by_name(setup["model"], setup["base_link"]))
    data = vehicle.Data(model)
    lf, lb = plant.links[-1].length_m / 2, plant.links[0].length_m / 2
    lp = np.asarray([m["link_position"] for m in truth], dtype=float)  # (N, 9, 3)
    lq = np.asarray([m["link_quaternion"] for m in truth], dtype=float)
    R9, R1, R5 = _rotations(lq[:, -1]), _rotations(lq[:, 0]), _rotations(lq[:, 4])
    actual = {
        "front": (lp[:, -1] + lf * R9[:, :, 0], R9),
        "back": (lp[:, 0] - lb * R1[:, :, 0], R1),
        "centre": (lp[:, 4], R5),
    }
    q_d = _stack(telemetry, "q_d")
    cache: dict[bytes, tuple] = {}
    rel = []
    for qd in q_d:  # the ends and the centre link relative to the base, once per joint reference
        key = qd.tobytes()
        if key not in cache:
            (pf, Rf), (pb, Rb) = vehicle.end_poses(model, data, vehicle.configuration(q=qd))
            p, R = vehicle.link_poses(model, data, vehicle.configuration(q=qd))
            cache[key] = (pf, Rf, pb, Rb, p[4], R[4])
        rel.append(cache[key])
    Rd = _rotations(_stack(telemetry, "quaternion_d"))
    pd = _stack(telemetry, "position_d")
    desired = {}
    for name, (ip, iR) in (("front", (0, 1)), ("back", (2, 3)), ("centre", (4, 5))):
        p_rel = np.asarray([r[ip] for r in rel])
        R_rel = np.asarray([r[iR] for r in rel])
        desired[name] = (pd + np.einsum("nij,nj->ni", Rd, p_rel), Rd @ R_rel)

    def pose(name):
        (p, R), (p_d, R_d) = actual[name], desired[name]
        return {"position": p - p_d, "orientation": wrap(_euler_of(R) - _euler_of(R_d))}

    if setup["tasks"] == "centre_pitch_yaw":
        return [pose("centre")] + [{"orientation": pose(e)["orientation"][:, 1:]} for e in ("front", "back")]
    return [pose("front"), pose("back")]


def compute_metrics(
    log: RunLog, window: tuple[float, float] | None = None, how: str = "auto", scenario: dict | None = None
) -> dict:
    """Every figure of a run (see the module docstring for the definitions). `window` = (start, end) in
    seconds from the run's first stamp restricts the samples used for tracking and inputs. `scenario`: the
    run's resolved scenario (default: ``scenario.json`` beside the MCAP), for the truth task errors."""
    t0 = start_ns(log)
    tel_all = log.get(TELEMETRY)
    truth, tel, used = match(_in_window(log.get(TRUTH), t0, window), _in_window(tel_all, t0, window), how)
    n_matched = len(truth)
    truth, tel = usable(truth, tel)
    errors = tracking_errors(truth, tel)
    tracking = {
        "position": _group(errors["position"], "m"),
        "orientation": _group(errors["orientation"], "rad", True),
        "joints": _group(errors["joints"], "rad", True),
    }
    tasks = _task_groups(tel)
    setup = task_setup(log, scenario)
    if setup is not None and truth:
        tracking["tasks"] = [
            {g: _group(e, "m") if g == "position" else _group(e, "rad", True) for g, e in task.items()}
            for task in truth_task_errors(truth, tel, setup)
        ]
        tracking["tasks_source"] = "truth"
        if tasks:
            tracking["tasks_estimated"] = tasks
    elif tasks:
        tracking["tasks"] = tasks
        tracking["tasks_source"] = "controller estimate"
    integrity = _integrity(log)
    integrity.update(matched_samples=n_matched, unusable_samples=n_matched - len(truth), match=used)
    first = tel_all[0] if tel_all else {}
    last_ns = max(
        (
            int(m["header"]["stamp_ns"])
            for suffix, msgs in log.topics.items()
            if suffix != EVENTS
            for m in msgs
        ),
        default=t0,
    )  # ops/events may be stamped on another clock
    return {
        "source": {
            "mcap": str(log.path),
            "messages_read": log.messages_read,
            "complete": log.complete,
            "stop_reason": log.stop_reason,
            "decode_errors": log.decode_errors,
            "damage": log.damage,
            "orphans": log.orphans,
            "foreign": log.foreign,
        },
        "run": {
            "run_id": log.run_id,
            "law": first.get("law", ""),
            "observer": first.get("observer", ""),
            "scenario": {
                k.removeprefix("scenario."): v
                for k, v in log.metadata.get("recorder.run", {}).items()
                if k.startswith("scenario.")
            },
            "period_s": period_s(log),
            "duration_s": (last_ns - t0) * 1e-9,
            "window_s": list(window) if window else None,
        },
        "tracking": tracking,
        "inputs": _inputs(_by_tick(_in_window(log.get(DESIRED), t0, window))),
        "timing": _timing(tel_all),
        "integrity": integrity,
        "recorder": log.metadata,
        "health": health(log, t0),
    }


HEALTH = {
    "diverged_position_m": 1.0,
    "diverged_orientation_rad": math.radians(45.0),
    "saturated_share": 0.2,
    "thruster_limit": 100.0,
    "saturated_fraction_of_limit": 0.995,
}
"""When a run is "degraded" (`health`): the position error |p - p_d| above 1 m or an orientation error
component above 45 deg (diverged: the inspection case's set-points are 0.5 m and 10 deg apart); a thruster
command at |u| >= 99.5 (of 100) or a joint torque at its limit on more than 20 % of the driver's ticks
(saturated); a mocap frame lost because the base left the tracked volume or surfaced; any input refused as
malformed by a node or the recorder; any part of the log lost."""


def _joint_limit(log: RunLog) -> float | None:
    """The vehicle's joint torque limit [Nm], from the run directory's scenario.json (None without it)."""
    path = log.path.parent / "scenario.json"
    try:
        import vehicle

        veh = json.loads(path.read_text()).get("vehicle", {})
        desc = vehicle.by_name(
            veh.get("plant_model") or veh.get("model", "eelume_2020"), veh.get("base_link")
        )
        return None if desc.joint_mode == "position" else float(desc.joint_torque_limit_nm)
    except Exception:  # noqa: BLE001 - a bare MCAP: no joint limit known
        return None


def _refused_inputs(log: RunLog) -> dict[str, int]:
    """Inputs refused as malformed, per node (each runner's closing perf report on ops/events) and by the
    recorder (its summary), only the non-zero ones."""
    out: dict[str, int] = {}
    for m in log.get(EVENTS):
        if m.get("kind") != "info" or not str(m.get("text", "")).startswith("{"):
            continue
        try:
            n = int(json.loads(m["text"]).get("malformed", 0))
        except (ValueError, TypeError, AttributeError):
            continue
        if n:
            out[m.get("node") or "?"] = out.get(m.get("node") or "?", 0) + n
    summary = log.metadata.get("recorder.summary", {}).get("json")
    if summary:
        try:
            n = sum(int(t.get("malformed", 0)) for t in json.loads(summary).get("topics", {}).values())
        except (ValueError, TypeError, AttributeError):
            n = 0
        if n:
            out["recorder"] = n
    return out


def health(log: RunLog, t0: int | None = None) -> dict:
    """How the run went (thresholds in `HEALTH`): ``status`` "completed" or "degraded", and ``findings``, each
    {kind, first_s (seconds from the run's start, None when not a moment), share, text}."""
    t0 = start_ns(log) if t0 is None else t0
    findings: list[dict] = []

    def add(kind: str, first_ns: int | None, text: str, share: float | None = None) -> None:
        first_s = None if first_ns is None else (int(first_ns) - t0) * 1e-9
        findings.append(
            {
                "kind": kind,
                "first_s": first_s,
                "share": share,
                "text": text + ("" if first_s is None else f", first at {first_s:.2f} s"),
            }
        )

    truth, tel, _ = match(log.get(TRUTH), log.get(TELEMETRY))
    truth, tel = usable(truth, tel)
    if truth:
        e = tracking_errors(truth, tel)
        stamps = _stamps(truth)
        pos = np.linalg.norm(e["position"], axis=1)
        ori = np.max(np.abs(e["orientation"]), axis=1)
        bad = (
            ~np.isfinite(pos)
            | (pos > HEALTH["diverged_position_m"])
            | (ori > HEALTH["diverged_orientation_rad"])
        )
        if bad.any():
            i = int(np.argmax(bad))
            add(
                "diverged",
                stamps[i],
                f"diverged: position error {pos[i]:.2f} m, orientation error "
                f"{math.degrees(ori[i]):.1f} deg (bounds {HEALTH['diverged_position_m']:g} m, "
                f"{math.degrees(HEALTH['diverged_orientation_rad']):g} deg)",
                float(bad.mean()),
            )
    mocap = log.get(MOCAP)
    for reason, what in (("volume", "left the tracked volume"), ("surface", "surfaced (markers lost)")):
        lost = [m for m in mocap if not m.get("valid") and m.get("reason") == reason]
        if lost:
            add(
                f"mocap_{reason}",
                min(m["header"]["stamp_ns"] for m in lost),
                f"{what}: {len(lost)} of {len(mocap)} mocap frames",
                len(lost) / len(mocap),
            )
    driver = _by_tick(log.get(DRIVER))
    if driver:
        stamps = _stamps(driver)
        limit = HEALTH["thruster_limit"] * HEALTH["saturated_fraction_of_limit"]
        thr = np.asarray(
            [max((abs(u) for u in m.get("thruster_command") or [0.0]), default=0.0) >= limit for m in driver]
        )
        jl = _joint_limit(log)
        rows = [("thrusters", thr)]
        if jl:
            jl *= HEALTH["saturated_fraction_of_limit"]
            rows.append(
                (
                    "joints",
                    np.asarray(
                        [
                            max((abs(u) for u in m.get("joint_torque") or [0.0]), default=0.0) >= jl
                            for m in driver
                        ]
                    ),
                )
            )
        for name, sat in rows:
            if sat.mean() > HEALTH["saturated_share"]:
                add(
                    f"saturated_{name}",
                    stamps[int(np.argmax(sat))],
                    f"{name} saturated on {100 * sat.mean():.0f} % of the driver's ticks",
                    float(sat.mean()),
                )
    holes: dict[str, int] = {}
    first_hole = None
    for suffix, msgs in sorted(log.topics.items()):
        if suffix == EVENTS:
            continue
        gaps, _ = _seq_gaps(msgs)
        if gaps:
            holes[suffix] = gaps
            last: dict[str, int] = {}
            for m in msgs:  # the first message after a gap: where the hole ends
                h = m["header"]
                prev = last.get(h["source"])
                if prev is not None and h["seq"] > prev + 1:
                    first_hole = h["stamp_ns"] if first_hole is None else min(first_hole, h["stamp_ns"])
                    break
                last[h["source"]] = h["seq"]
    if holes:
        add(
            "log_holes",
            first_hole,
            f"the log misses {sum(holes.values())} messages by sequence number ("
            + ", ".join(f"{k} {v}" for k, v in holes.items())
            + "; a stalled observer or a lost publisher)",
        )
    refused = _refused_inputs(log)
    if log.decode_errors and "recorder" not in refused:  # no recorder summary (killed): the log's own count
        refused["log"] = log.decode_errors
    if refused:
        add(
            "refused_inputs",
            None,
            "inputs refused as malformed: " + ", ".join(f"{k} {v}" for k, v in sorted(refused.items())),
        )
    if log.damage or log.orphans:
        add(
            "log_damaged",
            None,
            f"log: {len(log.damage)} damaged part(s) skipped, {log.orphans} messages whose channel was lost",
        )
    return {
        "status": "degraded" if findings else "completed",
        "findings": findings,
        "refused_inputs": refused,
        "thresholds": dict(HEALTH),
    }


def _inputs(desired: list[dict]) -> dict:
    """RMS of tau_thr, tau_q and of their finite-difference rates (Tables 5.3, 6.6, 6.8, 7.7, 7.13)."""
    inputs = {}
    if desired:
        stamps = _stamps(desired) * 1e-9
        for name, unit in (("thrust", "N"), ("joint_torque", "Nm")):
            x = _stack(desired, name)
            inputs[name] = {"rms": rms(x), "max": max_abs(x), "unit": unit}
            inputs[name + "_rate"] = {"rms": rms(finite_rate(x, stamps)), "unit": unit + "/s"}
    return inputs


def _timing(tel: list[dict]) -> dict:
    """Controller compute time, deadline misses, skipped ticks, input ages and stale inputs."""
    if not tel:
        return {}
    ages: dict[str, list[int]] = {}
    stale: dict[str, int] = {}
    for m in tel:
        for k, v in (m.get("input_age_ns") or {}).items():
            ages.setdefault(k, []).append(v)
        for k in m.get("stale") or []:
            stale[k] = stale.get(k, 0) + 1
    return {
        "compute_ms": _percentiles(np.asarray([m.get("compute_ns", 0) for m in tel], float), 1e-6),
        "budget_ms": float(np.median([m.get("budget_ns", 0) for m in tel])) * 1e-6,
        "deadline_misses": _counter_total([m.get("deadline_misses", 0) for m in tel]),
        "ticks_skipped": _counter_total([m.get("ticks_skipped", 0) for m in tel]),
        "input_age_ms": {k: _percentiles(np.asarray(v, float), 1e-6) for k, v in sorted(ages.items())},
        "stale_inputs": dict(sorted(stale.items())),
    }


def _integrity(log: RunLog) -> dict:
    """Per topic: messages, sequence gaps, missing ticks; mocap validity; driver watchdog; fault events."""
    topics = {}
    for suffix, msgs in sorted(log.topics.items()):
        gaps, disorder = _seq_gaps(msgs)
        entry = {"messages": len(msgs), "seq_gaps": gaps, "seq_disorder": disorder}
        ticks = sorted({int(m["tick"]) for m in msgs if "tick" in m})
        if ticks and suffix != EVENTS:
            entry.update(
                first_tick=ticks[0], last_tick=ticks[-1], missing_ticks=ticks[-1] - ticks[0] + 1 - len(ticks)
            )
        topics[suffix] = entry
    out: dict = {"topics": topics}
    mocap = log.get(MOCAP)
    if mocap:
        valid = np.asarray([bool(m.get("valid")) for m in mocap])
        reasons: dict[str, int] = {}
        for m in mocap:
            if not m.get("valid"):
                reasons[m.get("reason") or "unknown"] = reasons.get(m.get("reason") or "unknown", 0) + 1
        edges = np.flatnonzero(np.diff(np.r_[1, valid.astype(int), 1]) != 0)
        outages = np.diff(edges)[::2] if (~valid).any() else []
        out["mocap"] = {
            "frames": len(mocap),
            "valid": int(valid.sum()),
            "valid_fraction": float(valid.mean()),
            "reasons": reasons,
            "longest_outage_frames": int(max(outages, default=0)),
        }
    driver = log.get(DRIVER)
    if driver:
        out["driver"] = {
            "commands": len(driver),
            "watchdog": int(sum(bool(m.get("watchdog")) for m in driver)),
            "disarmed": int(sum(not m.get("armed", True) for m in driver)),
        }
    out["events"] = [
        {"kind": m.get("kind"), "node": m.get("node", ""), "text": m.get("text", "")[:200]}
        for m in log.get(EVENTS)
        if m.get("kind") in ("stall", "error", "fault")
    ]
    return out


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def write_metrics(metrics: dict, path: str | Path) -> Path:
    """metrics.json (non-finite numbers as null)."""
    path = Path(path)
    path.write_text(json.dumps(_json_safe(metrics), indent=2, sort_keys=True) + "\n")
    return path


def find_mcap(run: str | Path) -> Path:
    """A run directory (its one ``*.mcap``) or an MCAP file."""
    run = Path(run)
    if run.is_dir():
        found = sorted(run.glob("*.mcap"))
        if len(found) != 1:
            raise ValueError(f"run directory {str(run)!r} holds {len(found)} .mcap files, expected one")
        return found[0]
    if not run.exists():
        raise ValueError(f"{str(run)!r}: no such file or run directory")
    if run.suffix != ".mcap" or not run.is_file():
        raise ValueError(f"{str(run)!r} is neither a run directory nor an .mcap file")
    return run


def analyze(run: str | Path, report: bool = True, window=None) -> dict:
    """Read one run, write RUN/metrics.json and (with `report`) RUN/report/report.md with its plots."""
    mcap = find_mcap(run)
    log = read_mcap(mcap)
    metrics = compute_metrics(log, window=window)
    run_dir = mcap.parent
    write_metrics(metrics, run_dir / "metrics.json")
    if report:
        from ops import report as report_mod

        report_mod.write_report(log, metrics, run_dir / "report")
    return metrics


def main(argv: list[str] | None = None) -> int:
    """``ops analyze RUN... [--thesis TABLE] [--window START END] [--no-report] [--out FILE.md]``."""
    from ops import report as report_mod
    from ops import thesis_tables

    p = argparse.ArgumentParser(prog="ops analyze", description="Metrics, report, comparison from MCAP logs.")
    p.add_argument("runs", nargs="+", help="run directories or .mcap files")
    p.add_argument(
        "--thesis",
        action="append",
        default=[],
        metavar="TABLE",
        help="put the thesis's numbers beside ours: a table number (6.7, 6.8, 7.6, ...), "
        "optionally with a case after '@' (5.2@C-shape); repeatable",
    )
    p.add_argument("--window", nargs=2, type=float, metavar=("START", "END"), help="seconds from run start")
    p.add_argument("--no-report", action="store_true", help="only metrics.json and the terminal table")
    p.add_argument("--out", help="also write the comparison table (Markdown) to this file")
    p.add_argument("--angles", choices=("deg", "rad"), default="deg", help="angle unit of the comparison")
    from ops.jsonout import add_json_flag, emit

    add_json_flag(p)
    args = p.parse_args(argv)
    try:
        tables = [thesis_tables.parse_ref(t) for t in args.thesis]
        results = []
        for run in args.runs:
            m = analyze(run, report=not args.no_report, window=tuple(args.window) if args.window else None)
            results.append((report_mod.run_label(m, run), m))
            if not args.json:
                print(report_mod.terminal_summary(m, title=str(run)))
    except ValueError as exc:
        print(f"ops analyze: {exc}", file=sys.stderr)
        return 2
    text = ""
    if len(results) > 1 or tables:
        text = report_mod.comparison_markdown(results, tables, angles=args.angles)
        if not args.json:
            print(text)
        if args.out:
            Path(args.out).write_text(text)
    if args.json:
        emit(
            {
                "runs": [
                    {"run": str(run), "label": label, "metrics": m}
                    for run, (label, m) in zip(args.runs, results, strict=True)
                ],
                "comparison_markdown": text,
            }
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
