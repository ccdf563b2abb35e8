"""ops.mcapfile: the robust MCAP reader on real files written by the recorder's McapLog. A damaged chunk is
skipped and reading goes on after it, with the lost log-time range reported; a damaged length field is
resynchronised; missing, foreign and non-MCAP files are a clear McapFileError; and (hypothesis) no
truncation or bit flip of a real log makes the reader raise anything else or invent a message."""

from __future__ import annotations

import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import Writer
from test_ops_analysis import write_run

from ops import analysis as an
from ops import mcapfile
from ops.recorder import read_messages

N_TICKS = 60


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory):
    """A finished 60-tick log in chunks of ~4 kB (about one tick each: many chunks)."""
    path = tmp_path_factory.mktemp("mcapfile") / "run.mcap"
    write_run(path, n=N_TICKS, chunk_size=4096)
    return path.read_bytes()


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, total length) of every top-level chunk record."""
    out, pos = [], len(mcapfile.MAGIC)
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if op == 0x06:
            out.append((pos, 9 + length))
        if op == 0x02:
            break
        pos += 9 + length
    return out


def test_an_intact_log_reads_complete_with_every_message(log_bytes):
    found = mcapfile.scan_bytes(log_bytes)
    assert found.complete and not found.damage and not found.torn_tail
    assert len(found.messages) == 5 * N_TICKS and found.orphans == 0


def test_a_damaged_chunk_is_skipped_and_reading_goes_on_after_it(log_bytes, tmp_path):
    chunks = _chunks(log_bytes)
    assert len(chunks) > 10
    off, length = chunks[len(chunks) // 2]
    data = bytearray(log_bytes)
    data[off + length - 20] ^= 0xFF  # inside the compressed records: decompression or CRC fails
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(data))
    found = mcapfile.scan(path)
    assert len(found.damage) == 1 and found.complete
    d = found.damage[0]
    assert d.offset == off and d.length == length
    intact = mcapfile.scan_bytes(log_bytes)
    chunk = mcapfile._parse(0x06, log_bytes[off + 9 : off + length])
    lost = [r for r in mcapfile._chunk_records(chunk) if type(r).__name__ == "Message"]
    assert lost and len(found.messages) == len(intact.messages) - len(lost)
    assert all(d.start_ns <= m.log_time <= d.end_ns for m in lost)  # the range reported is the one lost
    last = max(m.log_time for _, m in intact.messages)
    assert max(m.log_time for _, m in found.messages) == last  # read on to the last tick
    # the analysis reads it too and says what it lost, the recorder's reader likewise
    log = an.read_mcap(path)
    assert log.damage and log.damage[0]["reason"].startswith("chunk:")
    assert len(list(read_messages(path))) == len(found.messages)


def test_a_damaged_length_field_is_resynchronised_on_the_next_chunk(log_bytes):
    chunks = _chunks(log_bytes)
    off, _ = chunks[3]
    data = bytearray(log_bytes)
    data[off + 1 : off + 9] = struct.pack("<Q", 1 << 40)  # a length past the end of the file
    found = mcapfile.scan_bytes(bytes(data))
    assert len(found.damage) == 1 and found.damage[0].offset == off
    assert found.damage[0].length == chunks[4][0] - off  # skipped exactly to the next chunk
    last = max(m.log_time for _, m in mcapfile.scan_bytes(log_bytes).messages)
    assert max(m.log_time for _, m in found.messages) == last  # read on to the last tick


def test_a_truncated_log_is_torn_not_damaged(log_bytes):
    chunks = _chunks(log_bytes)
    off, length = chunks[-3]
    found = mcapfile.scan_bytes(log_bytes[: off + length // 2])
    assert found.torn_tail and not found.complete and not found.damage
    assert 0 < len(found.messages) < 5 * N_TICKS


def test_missing_empty_and_non_mcap_files_are_clear_errors(tmp_path):
    with pytest.raises(mcapfile.McapFileError, match="no such file"):
        mcapfile.scan(tmp_path / "nope.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(mcapfile.McapFileError, match="empty"):
        mcapfile.scan(tmp_path / "empty.mcap")
    (tmp_path / "text.mcap").write_text("hello, not a log\n")
    with pytest.raises(mcapfile.McapFileError, match="not an MCAP file"):
        mcapfile.scan(tmp_path / "text.mcap")
    with pytest.raises(mcapfile.McapFileError, match="is not a file"):
        mcapfile.scan(tmp_path)


def _foreign(path, topic="/camera/image", data=b'{"x": 1}'):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="someone else")
        cid = w.register_channel(topic, "json", 0)
        for k in range(3):
            w.add_message(cid, log_time=k, publish_time=k, data=data)
        w.finish()


def test_a_foreign_mcap_and_headerless_messages(tmp_path):
    _foreign(tmp_path / "foreign.mcap")
    with pytest.raises(mcapfile.McapFileError, match="not a log of this rig"):
        an.read_mcap(tmp_path / "foreign.mcap")
    _foreign(tmp_path / "headerless.mcap", topic="aiauv/r1/plant/truth")
    with pytest.raises(mcapfile.McapFileError, match="3 without a readable header"):
        an.read_mcap(tmp_path / "headerless.mcap")


def test_headerless_messages_among_good_ones_are_counted_and_left_out(tmp_path):
    from bus import keys

    log = write_run(tmp_path / "run.mcap", n=20, finish=False)
    for bad in (b'{"tick": 3}', b"not json", b'{"header": {"seq": "x", "stamp_ns": 1}}'):
        log.write(keys.key("ana", "plant/truth"), bad, recv_ns=99)
    log.finish()
    read = an.read_mcap(tmp_path / "run.mcap")
    assert read.decode_errors == 3 and len(read.get("plant/truth")) == 20
    metrics = an.compute_metrics(read)
    assert metrics["source"]["decode_errors"] == 3


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 7)), max_size=4))
def test_fuzz_truncated_and_bit_flipped_logs(log_bytes, cut, flips):
    data = bytearray(log_bytes[: int(len(log_bytes) * cut)])
    for where, bit in flips:
        if data:
            data[min(int(where * len(data)), len(data) - 1)] ^= 1 << bit
    original = {bytes(m.data) for _, m in mcapfile.scan_bytes(log_bytes).messages}
    try:
        found = mcapfile.scan_bytes(bytes(data))
    except mcapfile.McapFileError:
        return  # a clear error (e.g. the magic was hit or cut)
    # whatever is read passed a CRC or came from an uncompressed top-level record: never more than was
    # written; with no flip at all, exactly a prefix of it
    assert len(found.messages) <= len(original)
    if not flips:
        assert all(bytes(m.data) in original for _, m in found.messages)
