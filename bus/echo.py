"""Print the decoded messages of a run, one JSON line each (an operator's tool).

``python -m bus.echo RUN_ID [--topic SUFFIX]... [--count N] [--timeout-s S] [--connect ENDPOINT]``

Each line is ``{"key": ..., "recv_ns": ..., "msg": {...}}``; a payload that does not decode is printed with
``"error"`` instead of ``"msg"``. Endpoints as every process: the scenario defaults, AIAUV_ZENOH_LISTEN /
AIAUV_ZENOH_CONNECT, or ``--connect`` (e.g. the launcher's ``tcp/127.0.0.1:PORT``).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from bus import keys
from bus.codec import DecodeError, decode, to_builtins
from bus.lifecycle import PassiveSubscriber
from bus.messages import TOPICS
from bus.session import BusConfig, open_session


def format_sample(run_id: str, key: str, payload: bytes, recv_ns: int) -> str:
    """One JSON line for a sample of the run (decoded with the type of its topic)."""
    line: dict = {"key": key, "recv_ns": recv_ns}
    suffix = keys.split(run_id, key)
    tp = TOPICS.get(suffix)
    if tp is None:
        line["error"] = f"unknown topic {suffix!r}"
    else:
        try:
            line["msg"] = to_builtins(decode(tp, payload, key))
        except DecodeError as exc:
            line["error"] = str(exc)
    return json.dumps(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bus.echo", description=__doc__.splitlines()[0])
    ap.add_argument("run_id")
    ap.add_argument("--topic", action="append", default=[], help="key suffix, e.g. plant/truth (repeatable)")
    ap.add_argument("--count", type=int, default=0, help="exit after this many messages (0: run on)")
    ap.add_argument("--timeout-s", type=float, default=0.0, help="exit after this long (0: run on)")
    ap.add_argument("--connect", action="append", default=[], help="endpoint to connect to (repeatable)")
    args = ap.parse_args(argv)
    keys.check_run_id(args.run_id)
    for t in args.topic:
        if t not in TOPICS:
            ap.error(f"unknown topic {t!r} (known: {', '.join(TOPICS)})")
    cfg = BusConfig().with_env()
    if args.connect:
        cfg = BusConfig(listen=cfg.listen, connect=tuple(args.connect))
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    session = open_session(cfg)
    subs = [PassiveSubscriber(session, args.run_id, keys.key(args.run_id, t)) for t in args.topic] or [
        PassiveSubscriber(session, args.run_id)
    ]
    end = time.monotonic() + args.timeout_s if args.timeout_s > 0 else float("inf")
    n = 0
    try:
        while not stop and time.monotonic() < end and (args.count == 0 or n < args.count):
            for sub in subs:
                item = sub.get(0.05 / len(subs))
                if item is not None and (args.count == 0 or n < args.count):
                    print(format_sample(args.run_id, *item), flush=True)
                    n += 1
    except BrokenPipeError:
        pass
    finally:
        for sub in subs:
            sub.close()
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
