"""The recorder: every message of one run into one MCAP file (DESIGN §9, issue 4).

`McapLog` is the pure part (no Zenoh): one channel per key ``aiauv/<run>/<suffix>`` with ``message_encoding
"json"`` and the topic's JSON Schema (``bus.messages.json_schema_bytes``, schema encoding ``"jsonschema"``);
the payload bytes are written exactly as they travelled. Chunks are compressed (zstd) and closed when they
exceed `chunk_size` bytes *or* have been open `max_chunk_age_s` seconds, whichever comes first, and every
closed
chunk goes straight to the OS (the stream is unbuffered): a recorder killed with SIGKILL loses at most the
open
chunk, i.e. at most ~`max_chunk_age_s` of traffic, and the file up to the last complete chunk is readable with
mcap's non-seeking reader (`read_messages`). At `finish()` a summary — per topic the message count, bytes and
sequence gaps from the ``header.seq`` of each publisher — is written as MCAP metadata ``"recorder.summary"``
and returned. At the start, ``"recorder.run"`` holds the run id, the pid and (``--scenario``) the scenario's
name, mode, seed, duration and command delay, as strings.

The chunk size: a lockstep tick of the 2020 rig (truth, sensors, clock, mocap, desired, telemetry, driver
command) is about 5.1 kB of JSON, 0.51 MB per second of traffic at 100 Hz; the default 256 kB chunk is
therefore about 0.5 s of traffic at 100 Hz (measured in tests/test_ops_recorder.py), and the 0.5 s age
limit bounds the loss when traffic is slower (measured: a SIGKILL loses at most ~50 ticks = 0.5 s).

The process (``python -m ops.recorder --run-id ID --out FILE.mcap``) subscribes passively to ``aiauv/<ID>/**``
(``bus.PassiveSubscriber``, reliable, never dropping), declares its liveliness token ``alive/recorder`` only
once subscribed (so the start barrier guarantees nothing is missed), and finishes the file on SIGTERM/SIGINT.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from bus import keys
from bus.messages import TOPICS, json_schema_bytes

CHUNK_SIZE = 256 * 1024
MAX_CHUNK_AGE_S = 0.5
SUMMARY_NAME = "recorder.summary"
CLOSE_TIMEOUT_S = 2.0


class _Header(msgspec.Struct):
    seq: int = -1
    source: str = ""
    stamp_ns: int = 0


class _Envelope(msgspec.Struct):
    header: _Header | None = None


_envelope = msgspec.json.Decoder(_Envelope)


class _Unbuffered:
    """A file whose every write reaches the OS at once (mcap's Writer would wrap a raw file in a
    BufferedWriter, and a SIGKILL would then lose the buffered tail of the last closed chunk)."""

    def __init__(self, path: Path):
        self._f = open(path, "wb", buffering=0)  # noqa: SIM115 - closed in close()

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


@dataclass
class TopicStats:
    """Counts of one channel; sequence checks per publisher (``header.source``)."""

    messages: int = 0
    bytes: int = 0
    gaps: int = 0
    """Messages missing between consecutive seq numbers of one publisher (seq jumped by more than one)."""
    gap_events: int = 0
    reordered: int = 0
    """Messages whose seq was not above the publisher's last one (duplicate or out of order)."""
    malformed: int = 0
    """Payloads whose header could not be read (recorded anyway)."""
    last_seq: dict[str, int] = field(default_factory=dict)

    def add(self, payload: bytes) -> _Header | None:
        """Count one payload; return its header (None when unreadable)."""
        self.messages += 1
        self.bytes += len(payload)
        try:
            header = _envelope.decode(payload).header
        except msgspec.DecodeError:
            header = None
        if header is None or header.seq < 0:
            self.malformed += 1
            return None
        last = self.last_seq.get(header.source)
        if last is not None:
            if header.seq <= last:
                self.reordered += 1
                return header
            if header.seq > last + 1:
                self.gaps += header.seq - last - 1
                self.gap_events += 1
        self.last_seq[header.source] = header.seq
        return header

    def as_dict(self) -> dict[str, Any]:
        return {
            "messages": self.messages,
            "bytes": self.bytes,
            "gaps": self.gaps,
            "gap_events": self.gap_events,
            "reordered": self.reordered,
            "malformed": self.malformed,
            "last_seq": dict(self.last_seq),
        }


class McapLog:
    """One run's MCAP file (see module docstring). `write` is not thread-safe: call it from one thread."""

    def __init__(
        self,
        path: str | Path,
        run_id: str,
        *,
        chunk_size: int = CHUNK_SIZE,
        max_chunk_age_s: float = MAX_CHUNK_AGE_S,
        compression: str = "zstd",
        metadata: dict[str, str] | None = None,
    ):
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size!r}")
        if not max_chunk_age_s > 0:
            raise ValueError(f"max_chunk_age_s must be > 0, got {max_chunk_age_s!r}")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"compression must be one of {list(comp)}, got {compression!r}")
        self.run_id = keys.check_run_id(run_id)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._prefix = keys.run_prefix(run_id) + "/"
        self._file = _Unbuffered(self.path)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp[compression])
        self._writer.start(profile="", library="aiauv-rig ops.recorder")
        self._max_age_ns = int(max_chunk_age_s * 1e9)
        self._chunk_opened_ns: int | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.stats: dict[str, TopicStats] = {}
        self.foreign = 0
        """Messages offered whose key is not under this run (never written: the isolation check)."""
        self.started_ns = time.time_ns()
        self.finished = False
        self._writer.add_metadata("recorder.run", {"run_id": run_id, **(metadata or {})})

    def _channel(self, key: str) -> int:
        cid = self._channels.get(key)
        if cid is not None:
            return cid
        suffix = key[len(self._prefix) :]
        tp = TOPICS.get(suffix)
        schema_id = 0
        if tp is not None:
            schema_id = self._schemas.get(tp.__name__, 0)
            if not schema_id:
                schema_id = self._writer.register_schema(tp.__name__, "jsonschema", json_schema_bytes(tp))
                self._schemas[tp.__name__] = schema_id
        cid = self._writer.register_channel(key, "json", schema_id, {"suffix": suffix})
        self._channels[key] = cid
        self.stats[suffix] = TopicStats()
        return cid

    def write(self, key: str, payload: bytes, log_ns: int | None = None) -> bool:
        """Record one message received on `key` at `log_ns` (the MCAP log time: receive instant on
        CLOCK_MONOTONIC, default now; publish time is the header's stamp). False (and counted in `foreign`)
        when `key` is not under this run."""
        if self.finished:
            raise ValueError(f"{self.path}: write after finish()")
        if not key.startswith(self._prefix):
            self.foreign += 1
            return False
        now = time.monotonic_ns() if log_ns is None else int(log_ns)
        cid = self._channel(key)
        suffix = key[len(self._prefix) :]
        header = self.stats[suffix].add(payload)
        seq = header.seq if header is not None else 0
        publish_ns = max(0, header.stamp_ns) if header is not None else 0
        self._writer.add_message(
            cid, log_time=now, data=bytes(payload), publish_time=publish_ns, sequence=seq & 0xFFFFFFFF
        )
        if self._chunk_opened_ns is None:
            self._chunk_opened_ns = time.monotonic_ns()
        self.maybe_flush()
        return True

    def maybe_flush(self) -> None:
        """Close the open chunk if it is older than `max_chunk_age_s` (call this when idle, too)."""
        if (
            self._chunk_opened_ns is not None
            and time.monotonic_ns() - self._chunk_opened_ns >= self._max_age_ns
        ):
            self.flush()

    def flush(self) -> None:
        """Close the open chunk now and hand it to the OS."""
        self._writer.flush()
        self._chunk_opened_ns = None

    @property
    def message_count(self) -> int:
        return sum(s.messages for s in self.stats.values())

    def summary(self) -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "messages": self.message_count,
            "gaps": sum(s.gaps for s in self.stats.values()),
            "foreign": self.foreign,
            "wall_s": (time.time_ns() - self.started_ns) / 1e9,
            "topics": {k: v.as_dict() for k, v in sorted(self.stats.items())},
        }

    def finish(self) -> dict[str, Any]:
        """Write the summary metadata, the MCAP summary section and footer; close the file. Idempotent."""
        if self.finished:
            return self.summary()
        summary = self.summary()
        meta = {
            "json": json.dumps(summary, sort_keys=True),
            "messages": str(summary["messages"]),
            "gaps": str(summary["gaps"]),
        }
        self._writer.add_metadata(SUMMARY_NAME, meta)
        self._writer.finish()
        self._file.close()
        self.finished = True
        return summary


def format_summary(summary: dict[str, Any]) -> str:
    """A small table of the summary, one line per topic."""
    lines = [
        f"recorder: {summary['messages']} messages, {summary['gaps']} missing by seq, run {summary['run_id']}"
    ]
    for topic, s in summary["topics"].items():
        lines.append(
            f"  {topic:<22} {s['messages']:>8} msgs {s['bytes'] / 1e6:>8.2f} MB  gaps {s['gaps']}"
            + (f"  reordered {s['reordered']}" if s["reordered"] else "")
            + (f"  malformed {s['malformed']}" if s["malformed"] else "")
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class LoggedMessage:
    topic: str
    log_ns: int
    publish_ns: int
    sequence: int
    data: bytes


def read_messages(path: str | Path) -> Iterator[LoggedMessage]:
    """Every message of an MCAP file in file order, with the non-seeking reader: works on a complete file and
    one whose writer was killed (no summary, no footer, a torn last record), stopping at the last complete
    chunk."""
    with open(path, "rb") as f:
        data = f.read()
    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True)
    it = reader.iter_messages(log_time_order=False)
    while True:
        try:
            _schema, channel, message = next(it)
        except StopIteration:
            return
        except Exception:  # a torn record at the end of a killed writer's file  # noqa: BLE001
            return
        yield LoggedMessage(
            channel.topic, message.log_time, message.publish_time, message.sequence, bytes(message.data)
        )


def read_summary(path: str | Path) -> dict[str, Any] | None:
    """The recorder's summary metadata, or None (e.g. the recorder was killed before finish())."""
    with open(path, "rb") as f:
        reader = NonSeekingReader(io.BytesIO(f.read()))
        try:
            for meta in reader.iter_metadata():
                if meta.name == SUMMARY_NAME:
                    return json.loads(meta.metadata["json"])
        except Exception:  # noqa: BLE001 - torn file: no summary
            return None
    return None


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m ops.recorder", description=__doc__.splitlines()[0])
    p.add_argument("--run-id", required=True)
    p.add_argument("--out", required=True, help="MCAP file to write")
    p.add_argument("--scenario", help="resolved scenario JSON (for the [bus] section)")
    p.add_argument("--chunk-size", type=int, default=CHUNK_SIZE)
    p.add_argument("--max-chunk-age", type=float, default=MAX_CHUNK_AGE_S)
    p.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    return p.parse_args(argv)


QUIET_S, DRAIN_MAX_S = 0.1, 1.0
"""After SIGTERM the recorder keeps recording until nothing has arrived for QUIET_S (DRAIN_MAX_S at most)."""


def main(argv: list[str] | None = None) -> int:
    """The recorder process (see module docstring). Exit 0 after a clean finish."""
    args = _parse(argv)
    from bus.lifecycle import PassiveSubscriber  # Zenoh only in the process part
    from bus.session import open_session, resolve

    resolved = json.loads(Path(args.scenario).read_text()) if args.scenario else {}
    section = resolved.get("bus", {})
    run_keys = ("name", "mode", "seed", "duration_s", "command_delay_ticks")  # what the report names
    run_meta = {f"scenario.{k}": str(v) for k, v in resolved.get("scenario", {}).items() if k in run_keys}
    stop = threading.Event()

    def _on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    log = McapLog(
        args.out,
        args.run_id,
        chunk_size=args.chunk_size,
        max_chunk_age_s=args.max_chunk_age,
        compression=args.compression,
        metadata={"pid": str(os.getpid()), **run_meta},
    )
    session = open_session(resolve(section), "recorder")
    try:
        sub = PassiveSubscriber(session, args.run_id)
        _token = session.liveliness().declare_token(keys.alive_key(args.run_id, "recorder"))  # noqa: F841
        print(f"recorder: recording {keys.run_all(args.run_id)} to {args.out}", flush=True)
        while not stop.is_set():
            item = sub.get(timeout_s=0.1)
            if item is not None:
                log.write(item[0], item[1], item[2])
                for key, payload, recv_ns in sub.drain():
                    log.write(key, payload, recv_ns)
            log.maybe_flush()
        # Stopped: keep what is still in flight (the launcher's last events go out just before it stops
        # us) until the run has been quiet for QUIET_S (DRAIN_MAX_S at most: inside the launcher's grace).
        end = time.monotonic() + DRAIN_MAX_S
        while time.monotonic() < end and (item := sub.get(timeout_s=QUIET_S)) is not None:
            log.write(item[0], item[1], item[2])
    finally:
        summary = log.finish()  # the file is complete before any Zenoh teardown
        print(format_summary(summary), flush=True)
        # Closing a Zenoh session was seen to hang (once in ~20 runs, while peers closed at the same time);
        # the log is finished by now, so a close that takes more than CLOSE_TIMEOUT_S ends the process.
        threading.Timer(CLOSE_TIMEOUT_S, lambda: os._exit(0)).start()
        session.close()
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
