"""Reading a run's MCAP file robustly: CRCs checked, a damaged chunk skipped, reading going on after it.

`scan(path)` reads the whole file record by record without seeking (so a killed writer's file, with no
summary and a torn last record, reads up to its last complete chunk). Each chunk is decompressed and its
CRC (the uncompressed data's CRC-32, MCAP spec) checked; a chunk that fails either, or whose records do not
parse, is skipped and reported as a `Damage` with the log-time range it held (from the chunk's own header).
A record whose length field is damaged (it would run past the end of the file, or its opcode is unknown) is
skipped by resynchronising on the next record that parses as a consistent chunk; the bytes and log-time range
skipped are reported too. A torn last record (a writer killed mid-write) is `torn_tail`, not damage.

Messages are yielded with their channel's topic, resolved over the whole file (a complete file's summary
repeats every channel, so messages of a channel whose defining chunk was lost are still placed); messages
whose channel is nowhere are counted in `orphans`.

Errors that make a file unreadable as a run log raise `McapFileError` (a ValueError) naming the file: missing,
not a file, not MCAP (bad magic), or no message at all. `ops analyze`/`ops replay` turn it into exit 2.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard comes with mcap's zstd support
    zstandard = None
try:
    import lz4.frame as lz4
except ImportError:  # pragma: no cover
    lz4 = None

MAGIC = b"\x89MCAP0\r\n"
_KNOWN = {int(o) for o in Opcode}
_MAX_UNCOMPRESSED = 1 << 31


class McapFileError(ValueError):
    """The file cannot be read as an MCAP log at all (the message names the file and why)."""


@dataclass(frozen=True)
class Damage:
    """A part of the file that could not be read: `offset`/`length` in bytes, the log-time range it held
    (ns, CLOCK_MONOTONIC as the recorder writes it; None when its header was unreadable too), why."""

    offset: int
    length: int
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None


@dataclass
class Scan:
    """What `scan` found: channels by id, messages in file order as (Channel | None, Message), metadata,
    damage, and whether the file ended properly (footer) or was torn."""

    path: Path
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[Channel | None, Message]] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    damage: list[Damage] = field(default_factory=list)
    complete: bool = False
    torn_tail: bool = False
    orphans: int = 0
    library: str = ""

    def lost_ranges_ns(self) -> list[tuple[int | None, int | None]]:
        return [(d.start_ns, d.end_ns) for d in self.damage]


def _chunk_records(chunk: Chunk) -> list:
    """The records of one chunk; raises ValueError on an unknown compression, a decompression failure, a CRC
    mismatch or a record that does not parse."""
    if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
        raise ValueError(f"implausible uncompressed size {chunk.uncompressed_size}")
    try:
        if chunk.compression == "zstd":
            data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            data = lz4.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise ValueError(f"unknown compression {chunk.compression!r}")
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own error types
        raise ValueError(f"decompression failed: {exc}") from None
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"uncompressed size {len(data)} != {chunk.uncompressed_size}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError(
            f"CRC mismatch (stored {chunk.uncompressed_crc:#010x}, data {zlib.crc32(data):#010x})"
        )
    out = []
    pos = 0
    while pos < len(data):
        if len(data) - pos < 9:
            raise ValueError("truncated record inside the chunk")
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = data[pos + 9 : pos + 9 + length]
        if len(body) != length:
            raise ValueError("record inside the chunk runs past its end")
        out.append(_parse(opcode, body))
        pos += 9 + length
    return [r for r in out if r is not None]


def _parse(opcode: int, body: bytes):
    """One record from its body bytes (None for record kinds we do not use); raises on a malformed body."""
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.CHANNEL:
            return Channel.read(stream)
        if opcode == Opcode.SCHEMA:
            return Schema.read(stream)
        if opcode == Opcode.MESSAGE:
            return Message.read(stream, len(body))
        if opcode == Opcode.CHUNK:
            return Chunk.read(stream)
        if opcode == Opcode.METADATA:
            return Metadata.read(stream)
        if opcode == Opcode.FOOTER:
            return Footer.read(stream)
        if opcode == Opcode.HEADER:
            from mcap.records import Header

            return Header.read(stream)
    except Exception as exc:  # noqa: BLE001 - struct.error, EndOfFile, UnicodeDecodeError, ...
        raise ValueError(f"malformed {Opcode(opcode).name.lower()} record: {type(exc).__name__}") from None
    return None


def _chunk_header(data: bytes, pos: int) -> tuple[int, int, int] | None:
    """(start_ns, end_ns, record length) when a consistent chunk record starts at `pos`, else None: the
    length field, the compression name and the data length must agree exactly (a resync point)."""
    if pos + 9 + 36 > len(data) or data[pos] != Opcode.CHUNK:
        return None
    (length,) = struct.unpack_from("<Q", data, pos + 1)
    if pos + 9 + length > len(data) or length < 40:
        return None
    start, end, _size, _crc, clen = struct.unpack_from("<QQQII", data, pos + 9)
    if clen > 8 or pos + 9 + 32 + clen + 8 > len(data):
        return None
    comp = data[pos + 9 + 32 : pos + 9 + 32 + clen]
    if comp not in (b"", b"zstd", b"lz4"):
        return None
    (dlen,) = struct.unpack_from("<Q", data, pos + 9 + 32 + clen)
    if 32 + clen + 8 + dlen != length or start > end:
        return None
    return start, end, length


def _resync(data: bytes, pos: int) -> int:
    """The offset of the next consistent chunk after `pos`, or len(data)."""
    p = pos + 1
    while True:
        p = data.find(bytes([Opcode.CHUNK]), p)
        if p < 0:
            return len(data)
        if _chunk_header(data, p) is not None:
            return p
        p += 1


def scan(path: str | Path) -> Scan:
    """Read `path` (see the module docstring). Raises McapFileError when it is not an MCAP log at all."""
    path = Path(path)
    if not path.exists():
        raise McapFileError(f"{str(path)!r}: no such file")
    if not path.is_file():
        raise McapFileError(f"{str(path)!r} is not a file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise McapFileError(f"{str(path)!r}: cannot read: {exc.strerror or exc}") from None
    return scan_bytes(data, path)


def scan_bytes(data: bytes, path: str | Path = "<bytes>") -> Scan:
    """`scan` of an MCAP file's bytes."""
    path = Path(path)
    if not data.startswith(MAGIC):
        what = "empty" if not data else "not an MCAP file (no MCAP magic at its start)"
        raise McapFileError(f"{str(path)!r}: {what}")
    out = Scan(path=path)
    raw: list[tuple[int, Message]] = []
    last_log_ns: int | None = None
    pos = len(MAGIC)
    n = len(data)
    while pos < n:
        if n - pos < 9:
            out.torn_tail = True
            break
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if opcode not in _KNOWN or end > n:
            nxt = _resync(data, pos)
            if nxt >= n and opcode in _KNOWN:
                out.torn_tail = True  # the writer died inside this record
                break
            nxt_start = _chunk_header(data, nxt)[0] if nxt < n else None
            out.damage.append(
                Damage(
                    pos,
                    nxt - pos,
                    f"unreadable record (opcode {opcode:#04x}, length {length})",
                    last_log_ns,
                    nxt_start,
                )
            )
            pos = nxt
            continue
        body = data[pos + 9 : end]
        try:
            record = _parse(opcode, body)
            records = _chunk_records(record) if isinstance(record, Chunk) else [record]
        except ValueError as exc:
            head = _chunk_header(data, pos) if opcode == Opcode.CHUNK else None
            start_ns, end_ns = (head[0], head[1]) if head else (last_log_ns, None)
            out.damage.append(
                Damage(pos, 9 + length, f"{Opcode(opcode).name.lower()}: {exc}", start_ns, end_ns)
            )
            pos = end
            continue
        for r in records:
            if isinstance(r, Channel):
                out.channels.setdefault(r.id, r)
            elif isinstance(r, Message):
                raw.append((r.channel_id, r))
                last_log_ns = r.log_time
            elif isinstance(r, Metadata):
                out.metadata[r.name] = dict(r.metadata)
            elif isinstance(r, Footer):
                out.complete = True
            elif r is not None and type(r).__name__ == "Header":
                out.library = r.library
        pos = end
        if out.complete:
            break
    for cid, m in raw:
        ch = out.channels.get(cid)
        if ch is None:
            out.orphans += 1
        out.messages.append((ch, m))
    return out
