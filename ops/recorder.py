"""The recorder: every message of one run into one MCAP file (issue 4).

`McapLog` is the pure part (no Zenoh): one channel per key ``aiauv/<run>/<suffix>``, named ``/<suffix>``
(`topic_of`: the run id is not in the topic names, so one Foxglove layout fits every run; it is in the
metadata ``recorder.run`` and the run directory's name), with ``message_encoding "json"`` and the topic's JSON
Schema (``bus.messages.json_schema_bytes``, schema encoding ``"jsonschema"``); the payload bytes are written
exactly as they travelled. The MCAP header's profile is `PROFILE` (``"aiauv"``: these topic names, JSON
messages with jsonschema schemas, the times below, the metadata and attachments named here).
Times: a message's **log_time is its ``header.stamp_ns``** (sim time in lockstep, CLOCK_MONOTONIC in real
time; a payload without a readable header takes the previous message's), so Foxglove's timeline is the run's
own; **publish_time is the wall instant (CLOCK_MONOTONIC) the recorder received it** (the publish instant
plus one hop). With a `FoxgloveScene` (`ops.foxglove`) each ``plant/truth`` also gives
``/foxglove/transforms`` and ``/foxglove/scene`` messages (Foxglove's well-known schemas) at the same log
time; with ``defer_derived`` (the process) they are made only while no bus message waits (`derive_pending`),
so that the bus's messages always come first: what is still pending at `finish()` is derived for at most
`DERIVE_AT_FINISH_S`, and what could not be derived (or exceeded `MAX_PENDING`) is counted in the summary
(``derived_skipped``).
Chunks are compressed (zstd) and closed when they
exceed `chunk_size` bytes *or* have been open `max_chunk_age_s` seconds, whichever comes first, and every
closed
chunk goes straight to the OS (the stream is unbuffered): a recorder killed with SIGKILL loses at most the
open
chunk, i.e. at most ~`max_chunk_age_s` of traffic, and the file up to the last complete chunk is readable with
mcap's non-seeking reader (`read_messages`). At `finish()` a summary — per topic the message count, bytes and
sequence gaps from the ``header.seq`` of each publisher — is written as MCAP metadata ``"recorder.summary"``
and returned. At the start, ``"recorder.run"`` holds the run id, the pid, the time definitions and
(``--scenario``) the scenario's name, mode, seed, duration and command delay, as strings; the resolved
scenario is attached as ``scenario.json``. The run's status is attached at `finish()` as ``status.json`` and
metadata ``"run.status"``: the launcher's status event (ops/events, kind ``info``, node ``recorder``, text
the status JSON), else the last ``stop`` event's reason, else ``{"known": "false"}``.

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
import collections
import io
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
from mcap.writer import CompressionType, Writer

from bus import keys
from bus.messages import TOPICS, json_schema_bytes
from ops.foxglove import FoxgloveScene, schema_bytes

CHUNK_SIZE = 256 * 1024
MAX_CHUNK_AGE_S = 0.5
SUMMARY_NAME = "recorder.summary"
CLOSE_TIMEOUT_S = 2.0
PROFILE = "aiauv"
MAX_PENDING, DERIVE_AT_FINISH_S = 6000, 1.0
STATUS_NAME = "run.status"
TIMES = {
    "log_time": "header.stamp_ns: sim time in lockstep, CLOCK_MONOTONIC in real time [ns]",
    "publish_time": "receive instant at the recorder, CLOCK_MONOTONIC [ns]",
}


def topic_of(suffix: str) -> str:
    """The MCAP topic of key suffix `suffix`: ``/plant/truth`` for ``aiauv/<run>/plant/truth``."""
    return "/" + suffix


def split_topic(topic: str) -> tuple[str, str]:
    """(run id, key suffix) of an MCAP topic: ``/plant/truth`` -> ("", "plant/truth"); the topics of logs
    written before the run id left the topic names: ``aiauv/<run>/plant/truth`` -> ("<run>", "plant/truth").
    """
    if topic.startswith(keys.ROOT + "/"):
        parts = topic.split("/", 2)
        if len(parts) == 3:
            return parts[1], parts[2]
    return "", topic.removeprefix("/")


class _Header(msgspec.Struct):
    seq: int = -1
    source: str = ""
    stamp_ns: int = 0


class _Envelope(msgspec.Struct):
    header: _Header | None = None


class _Event(msgspec.Struct):
    kind: str = ""
    node: str = ""
    text: str = ""


_envelope = msgspec.json.Decoder(_Envelope)
_event = msgspec.json.Decoder(_Event)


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
        foxglove: FoxgloveScene | None = None,
        scenario: bytes | None = None,
        defer_derived: bool = False,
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
        self._writer.start(profile=PROFILE, library="aiauv-rig ops.recorder")
        self._max_age_ns = int(max_chunk_age_s * 1e9)
        self._chunk_opened_ns: int | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.stats: dict[str, TopicStats] = {}
        self.foreign = 0
        """Messages offered whose key is not under this run (never written: the isolation check)."""
        self.started_ns = time.time_ns()
        self.finished = False
        self.foxglove = foxglove
        self.derived: dict[str, int] = {}
        """Messages written on channels derived here (the Foxglove ones), per topic."""
        self.defer_derived = defer_derived
        self._pending: collections.deque[tuple[bytes, int, int]] = collections.deque()
        self.derived_skipped = 0
        self.status: dict[str, str] = {}
        self._stop_reason: str | None = None
        self._last_log_ns = 0
        self._writer.add_metadata("recorder.run", {"run_id": run_id, **TIMES, **(metadata or {})})
        if scenario is not None:
            self._writer.add_attachment(
                time.time_ns(), 0, "scenario.json", "application/json", bytes(scenario)
            )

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
        cid = self._writer.register_channel(topic_of(suffix), "json", schema_id, {"suffix": suffix})
        self._channels[key] = cid
        self.stats[suffix] = TopicStats()
        return cid

    def _derived_channel(self, topic: str, schema: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema) or self._writer.register_schema(
                schema, "jsonschema", schema_bytes(schema)
            )
            self._schemas[schema] = sid
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid, {})
        return cid

    def write(self, key: str, payload: bytes, recv_ns: int | None = None) -> bool:
        """Record one message received on `key` at `recv_ns` (CLOCK_MONOTONIC, default now: the MCAP publish
        time; the log time is the header's stamp, see the module docstring). False (and counted in
        `foreign`) when `key` is not under this run."""
        if self.finished:
            raise ValueError(f"{self.path}: write after finish()")
        if not key.startswith(self._prefix):
            self.foreign += 1
            return False
        now = time.monotonic_ns() if recv_ns is None else int(recv_ns)
        cid = self._channel(key)
        suffix = key[len(self._prefix) :]
        header = self.stats[suffix].add(payload)
        seq = header.seq if header is not None else 0
        log_ns = max(0, header.stamp_ns) if header is not None else self._last_log_ns
        self._last_log_ns = log_ns
        self._writer.add_message(
            cid, log_time=log_ns, data=bytes(payload), publish_time=now, sequence=seq & 0xFFFFFFFF
        )
        if suffix == "ops/events":
            self._note_event(payload)
        elif suffix == "plant/truth" and self.foxglove is not None:
            if self.defer_derived:
                self._pending.append((bytes(payload), log_ns, now))
                if len(self._pending) > MAX_PENDING:
                    self._pending.popleft()
                    self.derived_skipped += 1
            else:
                self._derive(bytes(payload), log_ns, now)
        if self._chunk_opened_ns is None:
            self._chunk_opened_ns = time.monotonic_ns()
        self.maybe_flush()
        return True

    def _derive(self, payload: bytes, log_ns: int, recv_ns: int) -> None:
        for topic, schema, data in self.foxglove.derive(payload, log_ns):
            self._writer.add_message(
                self._derived_channel(topic, schema),
                log_time=log_ns,
                data=data,
                publish_time=recv_ns,
                sequence=self.derived.get(topic, 0) & 0xFFFFFFFF,
            )
            self.derived[topic] = self.derived.get(topic, 0) + 1

    @property
    def pending(self) -> int:
        """Truth messages whose Foxglove messages are deferred and not made yet."""
        return len(self._pending)

    def derive_pending(self, budget_s: float = 0.0) -> int:
        """Derive the deferred Foxglove messages, oldest first: one truth message's, then more while
        `budget_s` lasts; how many are left."""
        end = time.monotonic() + budget_s
        while self._pending:
            self._derive(*self._pending.popleft())
            if time.monotonic() >= end:
                break
        return len(self._pending)

    def _note_event(self, payload: bytes) -> None:
        """The run status from the launcher's status event (or the last stop event's reason)."""
        try:
            ev = _event.decode(payload)
        except msgspec.DecodeError:
            return
        if ev.kind == "info" and ev.node == "recorder":
            try:
                status = json.loads(ev.text)
            except ValueError:
                return
            if isinstance(status, dict):
                self.status = {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in status.items()}
        elif ev.kind == "stop":
            self._stop_reason = ev.text

    def run_status(self) -> dict[str, str]:
        """What the log knows of how the run ended (strings, as MCAP metadata holds them)."""
        if self.status:
            return {"known": "true", **self.status}
        if self._stop_reason is not None:
            return {"known": "true", "reason": self._stop_reason}
        return {"known": "false"}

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
            "derived": dict(sorted(self.derived.items())),
            "derived_skipped": self.derived_skipped + len(self._pending),
        }

    def abandon(self) -> None:
        """Close the file without writing anything more (after a write error: a disk full). The file reads
        up to its last complete chunk, as a killed writer's does."""
        if not self.finished:
            self.finished = True
            try:
                self._file.close()
            except OSError:
                pass

    def finish(self) -> dict[str, Any]:
        """Write the summary metadata, the MCAP summary section and footer; close the file. Idempotent."""
        if self.finished:
            return self.summary()
        if self._pending and not self.finished:
            self.derive_pending(DERIVE_AT_FINISH_S)
        summary = self.summary()
        meta = {
            "json": json.dumps(summary, sort_keys=True),
            "messages": str(summary["messages"]),
            "gaps": str(summary["gaps"]),
        }
        self._writer.add_metadata(SUMMARY_NAME, meta)
        status = self.run_status()
        self._writer.add_metadata(STATUS_NAME, status)
        self._writer.add_attachment(
            time.time_ns(),
            self._last_log_ns,
            "status.json",
            "application/json",
            json.dumps(status, sort_keys=True).encode(),
        )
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

    @property
    def suffix(self) -> str:
        """The key suffix (``plant/truth``) of the topic, in a log of either topic naming (`split_topic`)."""
        return split_topic(self.topic)[1]


def read_messages(path: str | Path) -> Iterator[LoggedMessage]:
    """Every message of an MCAP file in file order (`ops.mcapfile.scan`: CRCs checked, works on a complete
    file and one whose writer was killed, a damaged chunk skipped and reading going on after it)."""
    from ops.mcapfile import scan

    for channel, message in scan(path).messages:
        if channel is not None:
            yield LoggedMessage(
                channel.topic, message.log_time, message.publish_time, message.sequence, bytes(message.data)
            )


def read_summary(path: str | Path) -> dict[str, Any] | None:
    """The recorder's summary metadata, or None (e.g. the recorder was killed before finish())."""
    from ops.mcapfile import scan

    meta = scan(path).metadata.get(SUMMARY_NAME)
    return json.loads(meta["json"]) if meta and "json" in meta else None


def read_attachment(path: str | Path, name: str) -> bytes | None:
    """The data of attachment `name` (``scenario.json``, ``status.json``) of an MCAP file, or None."""
    from mcap.reader import NonSeekingReader

    with open(path, "rb") as f:
        reader = NonSeekingReader(io.BytesIO(f.read()))
        try:
            for att in reader.iter_attachments():
                if att.name == name:
                    return bytes(att.data)
        except Exception:  # noqa: BLE001 - torn file: what was read
            return None
    return None


RUN_KEYS = ("name", "mode", "seed", "duration_s", "command_delay_ticks")
"""The ``[scenario]`` keys the recorder notes in ``recorder.run`` (what the report names)."""


def run_metadata(resolved: Mapping[str, Any]) -> dict[str, str]:
    """``{"scenario.<key>": value}`` of a resolved scenario's `RUN_KEYS`, for the ``recorder.run`` metadata."""
    return {f"scenario.{k}": str(v) for k, v in resolved.get("scenario", {}).items() if k in RUN_KEYS}


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m ops.recorder", description=__doc__.splitlines()[0])
    p.add_argument("--run-id", required=True)
    p.add_argument("--out", required=True, help="MCAP file to write")
    p.add_argument("--scenario", help="resolved scenario JSON (for the [bus] section)")
    p.add_argument("--chunk-size", type=int, default=CHUNK_SIZE)
    p.add_argument("--max-chunk-age", type=float, default=MAX_CHUNK_AGE_S)
    p.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    p.add_argument("--no-foxglove", action="store_true", help="no /foxglove/* channels (ops.foxglove)")
    return p.parse_args(argv)


WRITE_ERROR_EXIT = 3
"""The recorder's exit code when it cannot write its file (disk full, ...): the launcher fails the run on it,
naming the file (the recorder's last log line), and stops every node in its safe order."""
QUIET_S, DRAIN_MAX_S = 0.1, 4.0
"""After SIGTERM the recorder keeps recording until nothing has arrived for QUIET_S (DRAIN_MAX_S at most:
inside the launcher's 5 s grace for it; a recorder behind the run on a busy host catches up meanwhile)."""


def main(argv: list[str] | None = None) -> int:
    """The recorder process (see module docstring). Exit 0 after a clean finish."""
    args = _parse(argv)
    from bus.lifecycle import PassiveSubscriber  # Zenoh only in the process part
    from bus.session import open_session, resolve
    from ops.monitor_scene import geometry_from_scenario

    scenario_bytes = Path(args.scenario).read_bytes() if args.scenario else None
    resolved = json.loads(scenario_bytes) if scenario_bytes else {}
    section = resolved.get("bus", {})
    run_meta = run_metadata(resolved)
    stop = threading.Event()

    def _on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    try:
        log = McapLog(
            args.out,
            args.run_id,
            chunk_size=args.chunk_size,
            max_chunk_age_s=args.max_chunk_age,
            compression=args.compression,
            metadata={"pid": str(os.getpid()), **run_meta},
            foxglove=None if args.no_foxglove else FoxgloveScene(geometry_from_scenario(resolved)),
            scenario=scenario_bytes,
            defer_derived=True,
        )
    except OSError as exc:
        print(f"recorder: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr, flush=True)
        return WRITE_ERROR_EXIT
    bus = resolve(section)
    # the nodes' scheduling (SCHED_FIFO at the run's priority, bus.node): a recorder on the ordinary scheduler
    # falls seconds behind a real-time rig on a busy host, and what is in flight when a node exits is lost
    from bus.clock import realtime_scheduling

    mode = resolved.get("scenario", {}).get("mode", "lockstep")
    realtime_scheduling(bus.lockstep_priority if mode == "lockstep" else bus.realtime_priority)
    session = open_session(bus, "recorder")
    write_error = ""
    try:
        sub = PassiveSubscriber(session, args.run_id)
        _token = session.liveliness().declare_token(keys.alive_key(args.run_id, "recorder"))
        print(f"recorder: recording {keys.run_all(args.run_id)} to {args.out}", flush=True)
        while not stop.is_set():
            item = sub.get(timeout_s=0.0 if log.pending else 0.1)
            if item is not None:
                log.write(item[0], item[1], item[2])
                for key, payload, recv_ns in sub.drain():
                    log.write(key, payload, recv_ns)
            elif log.pending:  # nothing waits: one truth message's deferred Foxglove messages
                log.derive_pending()
            log.maybe_flush()
        # Stopped: keep what is still in flight (the launcher's last events go out just before it stops
        # us) until the run has been quiet for QUIET_S (DRAIN_MAX_S at most: inside the launcher's grace).
        end = time.monotonic() + DRAIN_MAX_S
        while time.monotonic() < end and (item := sub.get(timeout_s=QUIET_S)) is not None:
            log.write(item[0], item[1], item[2])
    except OSError as exc:  # disk full, file too large, I/O error: stop, naming the file
        write_error = (
            f"recorder: cannot write {args.out}: {exc.strerror or exc} (errno {exc.errno}); "
            f"recording stopped, the file reads up to its last complete chunk"
        )
    finally:
        if write_error:
            log.abandon()
            print(write_error, file=sys.stderr, flush=True)
        else:
            try:
                summary = log.finish()  # the file is complete before any Zenoh teardown
                print(format_summary(summary), flush=True)
            except OSError as exc:
                write_error = f"recorder: cannot finish {args.out}: {exc.strerror or exc} (errno {exc.errno})"
                log.abandon()
                print(write_error, file=sys.stderr, flush=True)
        # Closing a Zenoh session was seen to hang (once in ~20 runs, while peers closed at the same time);
        # the log is finished by now, so a close that takes more than CLOSE_TIMEOUT_S ends the process.
        code = WRITE_ERROR_EXIT if write_error else 0
        threading.Timer(CLOSE_TIMEOUT_S, lambda: os._exit(code)).start()
        session.close()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
