"""How a node receives: a Python callback on Zenoh's thread vs Zenoh's own FIFO channel, CPU per message and
per-hop latency, measured in the same run.

    .venv/bin/python benchmarks/bench_bus_receive.py [--n 2000] [--work-us 0,500] [--no-doc]

A ping-pong between two processes on 127.0.0.1 with the rig's session config and publishers (reliable,
blocking congestion control, express), 600-byte payloads: the parent puts a ping, the echo child receives it,
burns `work_us` of CPU (a stand-in for on_tick; 0 = none), puts a pong; the parent receives the pong and puts
the next ping. The parent always receives the same way (a FIFO channel); the child receives in one of:

- ``callback`` (the baseline, the runner before this change): ``declare_subscriber(key, fn)``, where `fn`
  appends to a ``queue.SimpleQueue`` the node thread blocks on. zenoh-python runs such a callback on a
  Python thread of its own ("indirect" callback): Zenoh's thread -> channel -> callback thread (GIL) ->
  SimpleQueue -> node thread (GIL);
- ``callback-direct``: the same with ``zenoh.handlers.Callback(fn, indirect=False)`` (the callback takes the
  GIL on Zenoh's network thread);
- ``fifo``: ``declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))`` and ``recv()`` on the node
  thread: no Python code runs on Zenoh's side.

Reported per mode: round trip p50/p99 minus the child's work (two hops), the child's CPU per message
(getrusage user+system over the loop, minus the work) and the child's put() time p50/p99.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
from benchout import save

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HEADING = "## Bus receive path"
MODES = ("callback", "callback-direct", "fifo")


def _cpu_ns() -> int:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return round((r.ru_utime + r.ru_stime) * 1e9)


def _burn(us: float) -> None:
    """`us` of this thread's CPU time (not wall time: a preempted burn still costs the full amount)."""
    end = time.thread_time_ns() + round(us * 1e3)
    while time.thread_time_ns() < end:
        pass


def child(mode: str, run: str, n: int, work_us: float) -> None:
    import queue

    import zenoh

    from bus.lifecycle import _publisher
    from bus.session import BusConfig, open_session

    session = open_session(BusConfig().with_env())
    pub = _publisher(session, f"{run}/pong")
    if mode == "fifo":
        sub = session.declare_subscriber(f"{run}/ping", zenoh.handlers.FifoChannel(1024))

        def get():
            return sub.recv().payload.to_bytes()
    else:
        q = queue.SimpleQueue()

        def cb(sample):
            q.put((sample.payload.to_bytes(), time.monotonic_ns()))

        handler = cb if mode == "callback" else zenoh.handlers.Callback(cb, indirect=False)
        sub = session.declare_subscriber(f"{run}/ping", handler)

        def get():
            return q.get()[0]

    token = session.liveliness().declare_token(f"{run}/alive")
    puts = []
    first = get()  # the parent's first ping (warm-up, not counted)
    pub.put(first)
    cpu0 = _cpu_ns()
    for _ in range(n):
        data = get()
        _burn(work_us)
        t0 = time.perf_counter_ns()
        pub.put(data)
        puts.append(time.perf_counter_ns() - t0)
    cpu = _cpu_ns() - cpu0
    print(
        json.dumps(
            {
                "cpu_per_msg_us": cpu / n / 1e3 - work_us,
                "put_p50_us": np.percentile(puts, 50) / 1e3,
                "put_p99_us": np.percentile(puts, 99) / 1e3,
            }
        ),
        flush=True,
    )
    token.undeclare()
    sub.undeclare()
    session.close()


def measure(mode: str, n: int, work_us: float) -> dict:
    import zenoh

    from bus.lifecycle import _publisher
    from bus.session import env_for, launcher_configs, open_session

    run = f"bench/rx-{uuid.uuid4().hex[:8]}"
    hub, node = launcher_configs()
    session = open_session(hub)
    pub = _publisher(session, f"{run}/ping")
    sub = session.declare_subscriber(f"{run}/pong", zenoh.handlers.FifoChannel(1024))
    alive = session.liveliness().declare_subscriber(
        f"{run}/alive", zenoh.handlers.FifoChannel(16), history=True
    )
    env = {**os.environ, **env_for(node)}
    proc = subprocess.Popen(
        [sys.executable, __file__, "--child", mode, run, str(n), str(work_us)],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    alive.recv()
    time.sleep(0.3)  # the pong subscription has reached the child
    payload = b"x" * 600
    pub.put(payload)
    sub.recv()
    rtt = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        pub.put(payload)
        sub.recv()
        rtt.append(time.perf_counter_ns() - t0)
    out, _ = proc.communicate(timeout=60)
    alive.undeclare()
    sub.undeclare()
    session.close()
    r = json.loads(out.strip().splitlines()[-1])
    hop = (np.array(rtt) / 1e3 - work_us) / 2.0
    return {
        "mode": mode,
        "work_us": work_us,
        "hop_p50_us": float(np.percentile(hop, 50)),
        "hop_p99_us": float(np.percentile(hop, 99)),
        **r,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--work-us", default="0,500", help="comma-separated child work per message [us]")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds per mode (median reported)")
    ap.add_argument("--no-doc", action="store_true")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        mode, run, n, work = args.child
        child(mode, run, int(n), float(work))
        return 0
    load = os.getloadavg()[0]
    rows = []
    for work in (float(w) for w in args.work_us.split(",")):
        results = {m: [] for m in MODES}
        for _ in range(args.rounds):
            for m in MODES:
                results[m].append(measure(m, args.n, work))
        base = None
        for m in MODES:
            med = {k: float(np.median([r[k] for r in results[m]])) for k in results[m][0] if k != "mode"}
            base = base or med
            cpu, ratio = med["cpu_per_msg_us"], med["cpu_per_msg_us"] / base["cpu_per_msg_us"]
            rows.append(
                f"| {m} | {work:g} | {med['hop_p50_us']:.0f} | {med['hop_p99_us']:.0f} | "
                f"{cpu:.0f} | {ratio:.2f} | {med['put_p50_us']:.0f} | {med['put_p99_us']:.0f} |"
            )
    cmd = ".venv/bin/python benchmarks/bench_bus_receive.py"
    section = "\n".join(
        [
            HEADING,
            "",
            f"Ping-pong between two processes on 127.0.0.1, {args.n} round trips per measurement, {args.rounds} "
            f"interleaved rounds per mode (median), 600-byte payloads, the rig's publishers; the echo child "
            f"burns `work` µs of CPU per message before it answers (a stand-in for on_tick). Hop = (round trip - "
            f"work) / 2; CPU = the child's user+system time per message minus the work. 2 cores shared with the "
            f"rest of the team's work (load average {load:.1f} at the start). Baseline: `callback` (the runner's "
            f"receive path before). Reproduce: `{cmd}`.",
            "",
            "| child receives by | work [µs] | hop p50 [µs] | hop p99 [µs] | CPU per message [µs] | "
            "CPU / callback | put p50 [µs] | put p99 [µs] |",
            "|---|---|---|---|---|---|---|---|",
            *rows,
            "",
        ]
    )
    print(section)
    print(f"reproduce: {cmd}")
    if not args.no_doc:
        save(__file__, HEADING, section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
