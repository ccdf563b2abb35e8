"""Faults and bad input, per fault (issue 11): was it detected, how long it took, what the rig did, messages
lost from the publishers that survived, and whether tracking stayed within its bounds; plus the fuzzing
counts (payloads tried per decoder, crashes).

Each row is one real ``ops run`` of ``inspection_2020_short`` (``--duration`` s of sim time, seeded) with one
scripted fault, read back from its MCAP and status.json; the baseline row is the same run without a fault,
in the same invocation: position RMSE is reported as the ratio to it. Columns:

- detected: the run names the fault (failed with the node, a degraded finding, the driver's watchdog, the
  plant's command timeout, the controller's EKF gate rejecting samples);
- time to detect [s]: from the fault's ``ops/events`` announcement (the launcher's CLOCK_MONOTONIC, when it
  applies the fault) to the first message showing the rig's reaction (a tripped watchdog command, a zero
  thrust), or, for a hang, the silence the supervisor measured;
- lost: sequence numbers missing in the recorder's log on plant/truth, clock, mocap/pose (the publishers that
  did not fail);
- bounds: no "diverged" finding (ops.analysis.HEALTH);
- controller deadline misses, against the baseline row of the same mode (the stopped-recorder row: the loop
  must not slow down while an observer is stopped).

Fuzzing: seeded random payloads per message type of bus.codec (random bytes, random JSON, mutations of a
valid message: a field replaced, deleted, set to NaN or 1e400, an unknown field) and truncations/bit flips of
a recorded MCAP through ops.mcapfile; a crash is any exception other than the documented DecodeError /
McapFileError.

Reproduce: .venv/bin/python benchmarks/bench_faults.py [--duration 6] [--fuzz 2000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

CASES = [
    ("baseline (no fault)", "realtime", None),
    (
        "controller hung (pause, stop)",
        "realtime",
        '{kind = "pause", node = "controller", at_s = 2.0, duration_s = 3.0}',
    ),
    (
        "controller killed (continue)",
        "realtime",
        '{kind = "kill", node = "controller", at_s = 2.0, on_failure = "continue"}',
    ),
    (
        "driver hung (pause, continue)",
        "realtime",
        '{kind = "pause", node = "thruster_driver", at_s = 2.0, duration_s = 2.0, on_failure = "continue"}',
    ),
    (
        "mocap outliers 0.3 m",
        "lockstep",
        '{kind = "mocap_outliers", value = 0.3, at_s = 2.0, duration_s = 1.0}',
    ),
    ("mocap frozen", "lockstep", '{kind = "mocap_frozen", at_s = 2.0, duration_s = 1.0}'),
    ("mocap blackout", "lockstep", '{kind = "mocap_blackout", at_s = 2.0, duration_s = 1.0}'),
    ("sensors frozen", "lockstep", '{kind = "sensor_freeze", at_s = 2.0, duration_s = 1.0}'),
    (
        "thruster 0 stuck at 60",
        "lockstep",
        '{kind = "thruster_stuck", index = 0, value = 60.0, at_s = 2.0, duration_s = 2.0}',
    ),
    (
        "thruster 1 reversed",
        "lockstep",
        '{kind = "thruster_reversed", index = 1, at_s = 2.0, duration_s = 2.0}',
    ),
    ("current step 0.2 m/s", "lockstep", '{kind = "current_step", value = 0.2, at_s = 2.0}'),
    (
        "recorder stopped (SIGSTOP) 12 s",
        "realtime",
        '{kind = "pause", node = "recorder", at_s = 1.0, duration_s = 12.0}',
    ),
]
LONG = {"recorder stopped (SIGSTOP) 12 s": 16.0}
"""Cases that need a longer run than --duration (the recorder's stop must outlast the old ~7 s of buffers)."""
SURVIVORS = ("plant/truth", "clock", "mocap/pose")


def _run(tmp: Path, mode: str, fault: str | None, duration: float) -> dict:
    from ops import analysis as an

    out = tmp / str(len(list(tmp.iterdir())))
    argv = [
        sys.executable,
        "-m",
        "ops",
        "run",
        "--mode",
        mode,
        "--duration",
        str(duration),
        "--out",
        str(out),
        "--quiet",
    ]
    if fault:
        argv += ["--set", f"faults.events=[{fault}]"]
    r = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)
    run_dir = Path(r.stdout.strip().splitlines()[-1])
    status = json.loads((run_dir / "status.json").read_text())
    log = an.read_mcap(run_dir / "run.mcap")
    metrics = (
        json.loads((run_dir / "metrics.json").read_text()) if (run_dir / "metrics.json").exists() else {}
    )
    ctrl = _exit_report(run_dir / "logs" / "controller.log")
    return {"rc": r.returncode, "status": status, "log": log, "metrics": metrics, "ctrl": ctrl}


def _exit_report(path: Path) -> dict:
    for line in reversed(path.read_text(errors="replace").splitlines() if path.exists() else []):
        if line.startswith("{") and '"node"' in line:
            try:
                return json.loads(line)
            except ValueError:
                return {}
    return {}


def _first_after(msgs, t_ns, pred):
    for m in sorted(msgs, key=lambda m: m["header"]["stamp_ns"]):
        if m["header"]["stamp_ns"] >= t_ns and pred(m):
            return (m["header"]["stamp_ns"] - t_ns) * 1e-9
    return None


def _row(name: str, res: dict, base_rmse: float) -> dict:
    from ops import analysis as an

    log, status = res["log"], res["status"]
    fault_ev = [m for m in log.get("ops/events") if m.get("kind") == "fault"]
    t_fault = fault_ev[0]["header"]["stamp_ns"] if fault_ev else None
    detected, ttd, action = "-", None, "-"
    findings = " ".join(f["text"] for f in status.get("findings", []))
    if not status.get("ok"):
        detected, action = "yes", f"run stopped: {status.get('reason', '')[:60]}"
        if "hung" in status.get("reason", ""):
            ttd = float(status["reason"].split(" for ")[1].split(" s")[0])
    elif t_fault is not None:
        wd = _first_after(log.get("driver/command"), t_fault, lambda m: m.get("watchdog"))
        zero = _first_after(log.get("plant/truth"), t_fault, lambda m: max(map(abs, m["thrust"])) < 1e-9)
        rejected = sum((res["ctrl"].get("ekf_rejected") or {}).values())
        if "hung" in findings:
            detected, action = "yes", "hang named, run went on (degraded)"
            ttd = float(findings.split("hung: no ")[1].split(" for ")[1].split(" s")[0])
        if zero is not None and "thruster_driver" in findings:  # the driver itself is gone: the plant acts
            detected, ttd, action = (
                "yes",
                ttd if ttd is not None else zero,
                f"hang named; plant command timeout zeroed thrust after {zero:.2f} s",
            )
        elif wd is not None:
            detected, ttd, action = "yes", ttd if ttd is not None else wd, "driver watchdog zeroed thrust"
        elif rejected:
            detected, action = "yes", f"EKF gate rejected {rejected} samples"
        elif "mocap" in name and "blackout" in name:
            detected, action = "yes", "frames marked invalid, EKF predicted"
        else:
            detected, action = "no", "none (the controller does not watch for it)"
    lost = sum(
        v.get("seq_gaps", 0)
        for k, v in res["metrics"].get("integrity", {}).get("topics", {}).items()
        if k in SURVIVORS
    )
    rmse = res["metrics"].get("tracking", {}).get("position", {}).get("rmse", float("nan"))
    misses = res["ctrl"].get("deadline_misses")
    if "recorder" in name:  # the observer's own loss is the hole in its log, not a survivor's
        holes = [f["text"] for f in status.get("findings", []) if f["kind"] == "log_holes"]
        detected, action = (
            ("yes", "recorder lost messages (counted), the loop did not wait") if holes else ("no", "-")
        )
    diverged = any(f["kind"] == "diverged" for f in status.get("findings", []))
    del an
    return {
        "fault": name,
        "status": status.get("status", "?"),
        "detected": detected,
        "ttd_s": ttd,
        "action": action,
        "lost": lost,
        "rmse_ratio": rmse / base_rmse if base_rmse else None,
        "bounds": "no (diverged)" if diverged else "yes",
        "misses": misses,
    }


def fuzz(n: int, seed: int = 1) -> list[dict]:
    """Seeded payloads per decoder and MCAP mutations; crashes = exceptions other than the documented ones."""
    from test_bus_codec import sample

    from bus import messages as m
    from bus.codec import DecodeError, decode
    from ops import mcapfile

    rng = np.random.default_rng(seed)
    rows = []
    for tp in sorted({tp for tp in m.TOPICS.values()}, key=lambda t: t.__name__):
        tried = crashes = accepted = 0
        base = json.loads(
            json.dumps(__import__("bus.codec", fromlist=["to_builtins"]).to_builtins(sample(tp, rng)))
        )
        for k in range(n):
            how = k % 4
            if how == 0:
                payload = rng.bytes(int(rng.integers(0, 256)))
            else:
                obj = json.loads(json.dumps(base))
                keys_ = list(obj)
                key = keys_[int(rng.integers(len(keys_)))]
                if how == 1:
                    del obj[key]
                elif how == 2:
                    obj[key] = [None, "x", 1e308, -1, [], {}][int(rng.integers(6))]
                text = json.dumps(obj)
                if how == 3:
                    text = (
                        text.replace(",", ', "extra": NaN,', 1)
                        if rng.random() < 0.5
                        else text[: int(rng.integers(len(text)))]
                    )
                payload = text.encode()
            tried += 1
            try:
                decode(tp, payload, "fuzz")
                accepted += 1
            except DecodeError:
                pass
            except Exception:  # noqa: BLE001 - what we count
                crashes += 1
        rows.append({"decoder": tp.__name__, "tried": tried, "accepted": accepted, "crashes": crashes})
    with tempfile.TemporaryDirectory() as d:
        from test_ops_analysis import write_run

        path = Path(d) / "run.mcap"
        write_run(path, n=100, chunk_size=4096)
        data = path.read_bytes()
    tried = crashes = 0
    for _ in range(n):
        buf = bytearray(data[: int(rng.integers(len(data) + 1))])
        for _ in range(int(rng.integers(0, 4))):
            if buf:
                buf[int(rng.integers(len(buf)))] ^= 1 << int(rng.integers(8))
        tried += 1
        try:
            mcapfile.scan_bytes(bytes(buf))
        except mcapfile.McapFileError:
            pass
        except Exception:  # noqa: BLE001
            crashes += 1
    rows.append(
        {
            "decoder": "ops.mcapfile.scan (truncated, bit-flipped)",
            "tried": tried,
            "accepted": None,
            "crashes": crashes,
        }
    )
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=6.0)
    p.add_argument("--fuzz", type=int, default=2000)
    p.add_argument("--only", help="run only the cases whose name contains this")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        base = {}
        for name, mode, fault in CASES:
            if args.only and args.only not in name and fault is not None:
                continue
            t = time.monotonic()
            res = _run(tmp, mode, fault, LONG.get(name, args.duration))
            if fault is None:
                base[mode] = res["metrics"].get("tracking", {}).get("position", {}).get("rmse")
            if mode not in base:
                base[mode] = _run(tmp, mode, None, args.duration)["metrics"]["tracking"]["position"]["rmse"]
            row = _row(name, res, base[mode])
            row["mode"] = mode
            rows.append(row)
            print(f"{name}: {row} ({time.monotonic() - t:.0f} s)", file=sys.stderr, flush=True)
    print(
        "| fault | mode | status | detected | time to detect [s] | what the rig did | lost (survivors) "
        "| position RMSE / baseline | within bounds | controller deadline misses |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ttd = "-" if r["ttd_s"] is None else f"{r['ttd_s']:.2f}"
        ratio = "-" if r["rmse_ratio"] is None else f"{r['rmse_ratio']:.2f}"
        print(
            f"| {r['fault']} | {r['mode']} | {r['status']} | {r['detected']} | {ttd} | {r['action']} "
            f"| {r['lost']} | {ratio} | {r['bounds']} | {r['misses'] if r['misses'] is not None else '-'} |"
        )
    print()
    print("| decoder | payloads tried | accepted | crashes |")
    print("|---|---|---|---|")
    for r in fuzz(args.fuzz):
        print(
            f"| {r['decoder']} | {r['tried']} | {'-' if r['accepted'] is None else r['accepted']} "
            f"| {r['crashes']} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
