"""The cost of access control and authentication (bus.access): the lockstep real-time factor and the
real-time jitter of the whole rig with ``bus.access_control`` on (a router per run, every process its
authenticated client, access-control rules on every message) and off (the unauthenticated peer mesh), in
one run, interleaved (on, off, off, on, ...), short runs.

- lockstep: ``inspection_2020`` for ``--lockstep-s`` of sim time; RTF = sim time / wall time between the
  first and the last ``clock`` message in the MCAP log (as benchmarks/bench_lockstep.py);
- real time: ``inspection_2020_lab`` at 100 Hz for ``--realtime-s``; the controller's output jitter p99 and
  deadline misses (as benchmarks/bench_realtime.py).

Writes benchmarks/out/bench_access.json: ``figure`` (median lockstep RTF with access control), ``baseline``
(without), ``ratio`` (figure / baseline), ``bar`` (the ratio the rig should keep: 0.5, the router's extra hop
per message may halve a chain of four hops at most), ``command``, and ``realtime`` with the same keys for
the jitter p99 [ms] (ratio: on / off; bar: the real-time bar of 2 ms on the figure), and ``hop_us``: one
hop's latency on loopback peer to peer, through the router with access control, and through a router
without it (`hop_latency`).

Reproduce: /work/venv/bin/python benchmarks/bench_access.py [--rounds 2] [--lockstep-s 10] [--realtime-s 10]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from hoststeal import cpu_times, describe, steal_share

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from bench_realtime import figures  # noqa: E402

OUT = ROOT / "benchmarks" / "out" / "bench_access.json"
BAR_RATIO = 0.5
BAR_JITTER_P99_MS = 2.0


def lockstep(access: bool, sim_s: float, out_dir: Path) -> float:
    from rig_helpers import launch, load

    run = launch(load("inspection_2020", scenario__duration_s=sim_s, bus__access_control=access), out_dir)
    if not run.outcome.ok:
        raise SystemExit(f"lockstep run (access control {access}) failed: {run.explain()}")
    clock = [r.log_ns for r in run.log.by_suffix["clock"]]
    return (len(clock) - 1) / run.resolved["rates"]["controller_hz"] / ((clock[-1] - clock[0]) * 1e-9)


def realtime(access: bool, wall_s: float, out_dir: Path) -> dict:
    from rig_helpers import launch, load

    sc = load("inspection_2020_lab", scenario__duration_s=wall_s, bus__access_control=access)
    run = launch(sc, out_dir)
    if not run.outcome.ok:
        raise SystemExit(f"real-time run (access control {access}) failed: {run.explain()}")
    log = run.log
    desired = log.decoded("controller/desired")
    start_ns = log.events("start")[0].start_ns
    return figures(
        np.array([m.tick for m in desired]),
        np.array([m.header.stamp_ns for m in desired]),
        start_ns,
        log.perf("controller"),
    )


def hop_latency(n: int = 300, rounds: int = 3) -> dict:
    """One hop's latency on loopback [us, median]: a ``controller/desired``-sized put (1.3 kB) from one
    session to a subscriber in another, (a) peer to peer (access control off), (b) through the run's router
    with authentication and the access-control rules (bus.router) and (c) through a router without them (the
    topology's share of the cost); interleaved, `rounds` x `n` puts each."""
    import tempfile as tf
    import time
    import uuid
    from dataclasses import replace

    import zenoh

    from bus import access, keys
    from bus.lifecycle import _publisher
    from bus.router import open_router
    from bus.session import BusConfig, access_configs, launcher_configs, open_session

    def measure(pub_s, sub_s, key) -> list[float]:
        import threading

        got = []
        ev = threading.Event()

        def on_sample(sample) -> None:
            got.append(time.perf_counter_ns())
            ev.set()

        sub = sub_s.declare_subscriber(key, on_sample)
        pub = _publisher(pub_s, key)
        time.sleep(0.3)
        out = []
        data = b"x" * 1300
        for _ in range(n):
            k = len(got)
            ev.clear()
            t = time.perf_counter_ns()
            pub.put(data)
            if ev.wait(1.0) and len(got) > k:  # (a spinning wait would hold the GIL from the callback)
                out.append((got[-1] - t) * 1e-3)
        sub.undeclare()
        pub.undeclare()
        return out

    res: dict[str, list[float]] = {"peer": [], "router_acl": [], "router_plain": []}
    with tf.TemporaryDirectory() as tmp:
        run_id = f"hop-{uuid.uuid4().hex[:6]}"
        key = keys.key(run_id, "controller/desired")
        d = access.write_credentials(Path(tmp))
        for _ in range(rounds):
            hub, node = launcher_configs()
            with open_session(hub) as a, open_session(node) as b:
                res["peer"] += measure(b, a, key)
            rcfg, ccfg = access_configs()
            with open_router(run_id, rcfg, d):
                pub = replace(ccfg, credentials=str(access.credentials_path(tmp, "controller")))
                sub = replace(ccfg, credentials=str(access.credentials_path(tmp, "thruster_driver")))
                with open_session(pub) as a, open_session(sub) as b:
                    res["router_acl"] += measure(a, b, key)
            rcfg, ccfg = access_configs()
            cfg = zenoh.Config()
            cfg.insert_json5("mode", '"router"')
            cfg.insert_json5("scouting/multicast/enabled", "false")
            cfg.insert_json5("transport/unicast/lowlatency", "true")
            cfg.insert_json5("transport/unicast/qos/enabled", "false")
            cfg.insert_json5("listen/endpoints", json.dumps(list(rcfg.listen)))
            with zenoh.open(cfg):
                plain = BusConfig(mode="client", listen=(), connect=ccfg.connect, gossip=False)
                with open_session(plain) as a, open_session(plain) as b:
                    res["router_plain"] += measure(a, b, key)
    medians = {k: statistics.median(v) for k, v in res.items()}
    return medians | {"samples": {k: len(v) for k, v in res.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--lockstep-s", type=float, default=10.0)
    ap.add_argument("--realtime-s", type=float, default=10.0)
    args = ap.parse_args(argv)
    res: dict[bool, dict[str, list]] = {True: {"rtf": [], "rt": []}, False: {"rtf": [], "rt": []}}
    t0 = cpu_times()
    hops = hop_latency()
    print(f"one hop [us, median]: {hops}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            order = (True, False) if i % 2 == 0 else (False, True)
            for access in order:
                res[access]["rtf"].append(lockstep(access, args.lockstep_s, Path(tmp)))
                print(
                    f"round {i + 1}: lockstep, access control {'on ' if access else 'off'}: "
                    f"{res[access]['rtf'][-1]:.2f}x",
                    flush=True,
                )
            for access in reversed(order):
                res[access]["rt"].append(realtime(access, args.realtime_s, Path(tmp)))
                f = res[access]["rt"][-1]
                print(
                    f"round {i + 1}: real time, access control {'on ' if access else 'off'}: jitter p99 "
                    f"{f['jitter_p99']:.3f} ms, misses {f['misses']}",
                    flush=True,
                )
    steal = steal_share(t0, cpu_times())
    cmd = (
        f"/work/venv/bin/python benchmarks/bench_access.py --rounds {args.rounds} --lockstep-s "
        f"{args.lockstep_s:g} --realtime-s {args.realtime_s:g}"
    )
    on, off = statistics.median(res[True]["rtf"]), statistics.median(res[False]["rtf"])
    j_on = statistics.median(f["jitter_p99"] for f in res[True]["rt"])
    j_off = statistics.median(f["jitter_p99"] for f in res[False]["rt"])
    out = {
        "figure": on,
        "baseline": off,
        "ratio": on / off,
        "bar": BAR_RATIO,
        "command": cmd,
        "what": "lockstep real-time factor of inspection_2020 (median of the rounds), bus.access_control "
        "on (figure) / off (baseline)",
        "rounds": {"on": res[True]["rtf"], "off": res[False]["rtf"]},
        "realtime": {
            "figure": j_on,
            "baseline": j_off,
            "ratio": j_on / j_off if j_off else float("nan"),
            "bar": BAR_JITTER_P99_MS,
            "command": cmd,
            "what": "controller output jitter p99 [ms] of inspection_2020_lab at 100 Hz, access on / off",
            "misses": {
                "on": [f["misses"] for f in res[True]["rt"]],
                "off": [f["misses"] for f in res[False]["rt"]],
            },
            "late_p99_ms": {
                "on": [f["late_p99"] for f in res[True]["rt"]],
                "off": [f["late_p99"] for f in res[False]["rt"]],
            },
        },
        "hop_us": hops,
        "host_steal": describe(steal),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
