"""One-way latency of one Zenoh hop between two processes, beside a raw loopback TCP socket (same run).

    .venv/bin/python benchmarks/bench_zenoh.py [--n 2000] [--interval-s 0.001] [--no-write]

A child process sends `n` messages, one every `interval_s`, each the 8-byte CLOCK_MONOTONIC send instant
followed by a `plant/truth` message as the rig encodes it (about 600 bytes of JSON); the parent stamps each
arrival with CLOCK_MONOTONIC (shared by the processes of one Linux machine), so latency = arrival - send with
no clock offset. Three paths, one after the other, in the same run:

- ``tcp``: a raw loopback TCP socket (TCP_NODELAY), length-prefixed, a blocking reader thread: the baseline;
- ``zenoh``: a Zenoh put (reliable, blocking congestion control, express) to a subscriber callback, peers on
  127.0.0.1 with the rig's session config;
- ``zenoh+queue``: the same, measured where the bus runner's node thread takes it off its queue.

It also runs the lockstep demo loop (``tests/toy_chain.py``, 3 and 4 nodes) for 1000 ticks and reports wall
time per tick and the real-time factor at 100 Hz.
Figures go to benchmarks/out/ (run_all: docs/benchmarks.md) under "Zenoh hop latency".
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TOY_CHAIN = str(ROOT / "tests" / "toy_chain.py")  # the bus-only baseline chain
sys.path.insert(0, str(ROOT))

from benchout import row, save  # noqa: E402

from bus.codec import encode  # noqa: E402
from bus.messages import Truth  # noqa: E402
from bus.session import BusConfig, env_for, free_port, launcher_configs, open_session  # noqa: E402

HEADING = "## Zenoh hop latency"


def _payload() -> bytes:
    return encode(
        Truth(
            tick=1234,
            position=[1.234567, -0.5, -1.0],
            quaternion=[0.0, 0.0, 0.3826834, 0.9238795],
            q=[0.7853981] * 8,
            v=[0.1, 0.0, 0.0],
            omega=[0.0, 0.0, 0.01],
            qdot=[0.0] * 8,
            thrust=[12.5] * 12,
            joint_torque=[1.5] * 8,
            link_position=[[0.1, 0.2, -1.0]] * 9,
            link_quaternion=[[0.0, 0.0, 0.0, 1.0]] * 9,
        )
    )


def child(kind: str, where: str, n: int, interval_s: float) -> None:
    body = _payload()
    if kind == "tcp":
        s = socket.create_connection(("127.0.0.1", int(where)))
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        send = lambda data: s.sendall(struct.pack("<I", len(data)) + data)  # noqa: E731
    else:
        import zenoh

        session = open_session(BusConfig().with_env())
        pub = session.declare_publisher(
            "bench/hop",
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            express=True,
        )
        time.sleep(0.5)  # let the subscription reach us
        send = pub.put
    next_t = time.monotonic() + 0.05
    for _ in range(n):
        while time.monotonic() < next_t:
            time.sleep(max(next_t - time.monotonic() - 2e-4, 0))
        send(struct.pack("<q", time.monotonic_ns()) + body)
        next_t += interval_s
    time.sleep(0.2)
    if kind == "tcp":
        s.close()
    else:
        pub.undeclare()
        session.close()


def _spawn(kind, where, n, interval_s, env=None):
    return subprocess.Popen(
        [sys.executable, __file__, "--child", kind, where, "--n", str(n), "--interval-s", str(interval_s)],
        env=env,
    )


def measure_tcp(n, interval_s) -> np.ndarray:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    p = _spawn("tcp", str(srv.getsockname()[1]), n, interval_s)
    conn, _ = srv.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    f = conn.makefile("rb")
    lat = []
    for _ in range(n):
        size = struct.unpack("<I", f.read(4))[0]
        data = f.read(size)
        lat.append(time.monotonic_ns() - struct.unpack("<q", data[:8])[0])
    p.wait(30)
    conn.close()
    srv.close()
    return np.array(lat)


def measure_zenoh(n, interval_s) -> tuple[np.ndarray, np.ndarray]:
    hub, node = launcher_configs(free_port())
    q: queue.SimpleQueue = queue.SimpleQueue()
    at_callback = []
    with open_session(hub) as session:

        def callback(sample):
            t = time.monotonic_ns()
            data = sample.payload.to_bytes()
            at_callback.append(t - struct.unpack("<q", data[:8])[0])
            q.put(data)

        sub = session.declare_subscriber("bench/hop", callback)
        p = _spawn("zenoh", "", n, interval_s, env=dict(os.environ, **env_for(node)))
        at_queue = []
        for _ in range(n):
            data = q.get(timeout=30)
            at_queue.append(time.monotonic_ns() - struct.unpack("<q", data[:8])[0])
        p.wait(30)
        sub.undeclare()
    return np.array(at_callback), np.array(at_queue)


def lockstep_chain(ticks: int = 1000, with_mocap: bool = False) -> float:
    """Wall seconds per tick of the lockstep demo loop: plant -> controller -> driver -> plant (3 hops), or
    with mocap plant -> mocap -> controller -> driver -> plant (4 sequential hops, the rig's topology) while
    this process subscribes to everything of the run, as the recorder does."""
    from bus.lifecycle import Control, PassiveSubscriber

    hub, node = launcher_configs()
    env = dict(os.environ, **env_for(node))
    names = ["plant", "mocap", "controller", "driver"] if with_mocap else ["plant", "controller", "driver"]
    extra = ["--with-mocap"] if with_mocap else []
    with Control("bench_chain", hub) as ctl:
        rec = PassiveSubscriber(ctl.session, "bench_chain") if with_mocap else None
        procs = [
            subprocess.Popen(
                [sys.executable, TOY_CHAIN, r, "--run-id", "bench_chain", "--ticks", str(ticks), *extra],
                env=env,
                stdout=subprocess.PIPE,
            )
            for r in names
        ]
        ctl.wait_for(names, 30)
        t0 = time.perf_counter()
        ctl.start(names, delay_s=0.0)
        for p in procs:
            p.communicate(timeout=120)
        per_tick = (time.perf_counter() - t0) / ticks
        if rec is not None:
            rec.close()
        return per_tick


def _stats(lat_ns: np.ndarray, warmup: int) -> dict:
    x = lat_ns[warmup:] / 1e3
    return {
        "p50_us": float(np.percentile(x, 50)),
        "p99_us": float(np.percentile(x, 99)),
        "max_us": float(x.max()),
        "n": int(x.size),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--interval-s", type=float, default=0.001)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--child", nargs=2, metavar=("KIND", "WHERE"), help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="a short run (--n 500), for a check")
    args = ap.parse_args(argv)
    if args.quick and not args.child:
        args.n = 500
    if args.child:
        child(args.child[0], args.child[1], args.n, args.interval_s)
        return 0
    cmd = ".venv/bin/python benchmarks/bench_zenoh.py" + (f" --n {args.n}" if args.n != 2000 else "")
    print("reproduce with:", cmd, flush=True)
    warm = min(200, args.n // 10)
    tcp = _stats(measure_tcp(args.n, args.interval_s), warm)
    cb, qd = measure_zenoh(args.n, args.interval_s)
    zen, zq = _stats(cb, warm), _stats(qd, warm)
    per_tick = lockstep_chain()
    per_tick4 = lockstep_chain(with_mocap=True)
    import importlib.metadata as md

    rows = [
        ("raw TCP socket (baseline)", tcp),
        ("Zenoh put -> subscriber callback", zen),
        ("Zenoh put -> runner's queue (node thread)", zq),
    ]
    lines = [
        HEADING,
        "",
        f"One-way latency, two processes on 127.0.0.1, {args.n} messages of {len(_payload()) + 8} bytes "
        f"(a `plant/truth` JSON message) every {args.interval_s * 1e3:g} ms, first {warm} dropped as "
        f"warm-up; eclipse-zenoh {md.version('eclipse-zenoh')}, {os.cpu_count()} cores shared with the "
        f"rest of the team's work. Reproduce: `{cmd}`.",
        "",
        "| path | p50 [µs] | p99 [µs] | max [µs] | p50 / TCP p50 | p99 / TCP p99 |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in rows:
        lines.append(
            f"| {name} | {s['p50_us']:.0f} | {s['p99_us']:.0f} | {s['max_us']:.0f} | "
            f"{s['p50_us'] / tcp['p50_us']:.2f} | {s['p99_us'] / tcp['p99_us']:.2f} |"
        )
    lines += [
        "",
        f"Lockstep demo chain (`tests/toy_chain.py`: plant -> controller -> driver -> plant, 3 "
        f"hops and three small on_ticks per tick, 1000 ticks): {per_tick * 1e3:.2f} ms of wall time "
        f"per tick, {0.01 / per_tick:.1f}x real time at 100 Hz. With the rig's topology (plant -> "
        f"mocap -> controller -> driver -> plant, 4 sequential hops, `plant/truth` on the wire, a "
        f"recorder-like subscriber to everything): {per_tick4 * 1e3:.2f} ms per tick, "
        f"{0.01 / per_tick4:.1f}x real time (the bus's share of the 2 ms-per-tick budget of 5x real "
        f"time).",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    print(
        json.dumps(
            {
                "tcp": tcp,
                "zenoh": zen,
                "zenoh_queue": zq,
                "chain_ms_per_tick": per_tick * 1e3,
                "chain4_ms_per_tick": per_tick4 * 1e3,
            }
        )
    )
    if not args.no_write:
        save(
            __file__,
            HEADING,
            text,
            [
                row(
                    "one Zenoh hop between two processes, p50",
                    zen["p50_us"],
                    "µs",
                    "raw loopback TCP",
                    tcp["p50_us"],
                    "",
                    cmd,
                ),
                row(
                    "one Zenoh hop between two processes, p99",
                    zen["p99_us"],
                    "µs",
                    "raw loopback TCP",
                    tcp["p99_us"],
                    "",
                    cmd,
                ),
            ],
            quick=args.quick,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
