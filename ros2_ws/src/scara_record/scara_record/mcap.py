"""MCAP file writer (https://mcap.dev/spec, version 0): the container of the rosbag2 bags.

The layout is the one rosbag2's and rosbags' MCAP writers produce: a Header (profile ``ros2``);
the Schema and Channel records at the start of the first chunk; the messages in uncompressed
Chunks of about 1 MiB (the chunk ends after the first message that takes it past the limit), each
followed by one Message Index per channel; at close a Metadata record, Data End, and the summary
(Schemas, Channels, Chunk Indexes, Metadata Index, Statistics, Summary Offsets), Footer, magic.
Every chunk carries the CRC-32 of its records, which readers check (rosbags does).

Two ways in: :meth:`McapWriter.write` appends one message (the recorder's path, a few us);
:meth:`McapWriter.write_records` appends message records that are already laid out back to back
(the compiled engine builds them in native code, scara_record.blockwriter). Memory stays flat:
only the pending chunk and a ~100 byte index per written chunk are kept. A process that dies
leaves every chunk written (and :meth:`flush`\\ ed) readable by scara_record.bag.recover_bag.

Why not a library writer: rosbags' ``Writer.write`` and the ``mcap`` package's
``Writer.add_message`` both cost ~12 us per message here (Python per message, no bulk entry
point) and neither takes ready-made records; this module is the spec's writer side and nothing
else (docs/architecture.md, "Bags").
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["MAGIC", "MESSAGE_HEADER", "McapWriter", "OP"]

MAGIC = b"\x89MCAP0\r\n"
#: record opcodes (MCAP spec, "Records")
OP = {"header": 0x01, "footer": 0x02, "schema": 0x03, "channel": 0x04, "message": 0x05, "chunk": 0x06,
      "message_index": 0x07, "chunk_index": 0x08, "statistics": 0x0B, "metadata": 0x0C,
      "metadata_index": 0x0D, "summary_offset": 0x0E, "data_end": 0x0F}
#: a Message record's head: opcode, record length, channel id, sequence, log time, publish time (ns)
MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_CHUNK_HEAD = struct.Struct("<BQQQQI")      # opcode, length, start, end, uncompressed size, uncompressed crc
_INDEX_HEAD = struct.Struct("<BQHI")        # message index: opcode, length, channel id, entries length
_U32 = struct.Struct("<I")
_NO_TIME = 2**63 - 1


def _string(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _map(m: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in m.items())
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


class McapWriter:
    """Write a new MCAP file ``path`` (refuses an existing one); see the module docstring.

    ``chunk_bytes``: the chunk size limit (1 MiB, as rosbag2). Call :meth:`close` (or
    :meth:`abort`) when done.
    """

    def __init__(self, path: str | Path, *, library: str, profile: str = "ros2", chunk_bytes: int = 1 << 20) -> None:
        self.path = Path(path)
        self._f = self.path.open("xb")
        self._f.write(MAGIC + _record(OP["header"], _string(profile) + _string(library)))
        self._limit = int(chunk_bytes)
        self._schemas: list[bytes] = []          # record bodies, for the summary
        self._channels: list[bytes] = []
        self._chunk_index: list[bytes] = []
        self._metadata: list[tuple[str, bytes]] = []
        self.counts: dict[int, int] = {}         # channel id -> messages written
        self._start, self._end = _NO_TIME, 0     # log time span of the chunks written
        self._new_chunk()
        self.closed = False

    # ------------------------------------------------------------------ declarations

    def add_schema(self, name: str, encoding: str, data: str | bytes) -> int:
        """A Schema record (in the pending chunk and the summary); its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        raw = data.encode() if isinstance(data, str) else bytes(data)
        body = struct.pack("<H", sid) + _string(name) + _string(encoding) + _U32.pack(len(raw)) + raw
        self._schemas.append(body)
        self._chunk += _record(OP["schema"], body)
        return sid

    def add_channel(self, topic: str, schema_id: int, message_encoding: str, metadata: Mapping[str, str]) -> int:
        """A Channel record (in the pending chunk and the summary); its id (1, 2, ...)."""
        if not 0 < schema_id <= len(self._schemas):
            raise ValueError(f"{topic}: schema id {schema_id} was not added")
        cid = len(self._channels) + 1
        body = struct.pack("<HH", cid, schema_id) + _string(topic) + _string(message_encoding) + _map(metadata)
        self._channels.append(body)
        self._chunk += _record(OP["channel"], body)
        self.counts[cid] = 0
        return cid

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A Metadata record, written at :meth:`close` (rosbag2: ``rosbag2`` -> serialized_metadata)."""
        self._metadata.append((name, _string(name) + _map(values)))

    # ------------------------------------------------------------------ messages

    def write(self, channel_id: int, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one message (publish time = log time, sequence 0) to the pending chunk."""
        t = int(log_time_ns)
        index = self._index.get(channel_id)
        if index is None:
            if channel_id not in self.counts:
                raise ValueError(f"channel id {channel_id} was not added")
            index = self._index[channel_id] = []
        chunk = self._chunk
        index.append((t, len(chunk)))
        chunk += MESSAGE_HEADER.pack(OP["message"], 22 + len(data), channel_id, 0, t, t)
        chunk += data
        self.counts[channel_id] += 1
        if t < self._t0:
            self._t0 = t
        if t > self._t1:
            self._t1 = t
        if len(chunk) > self._limit:
            self.close_chunk()

    def write_records(self, buf: np.ndarray, rec_off: np.ndarray, rec_cid: np.ndarray, rec_ts: np.ndarray,
                      nbytes: int | None = None, rec_len: np.ndarray | None = None) -> None:
        """Append complete Message records (:data:`MESSAGE_HEADER` + data) laid out back to back.

        ``buf[:nbytes]`` (uint8) holds them; ``rec_off`` the offset of each, ``rec_cid`` its channel
        id, ``rec_ts`` its log time (ns). The pending chunk is closed first (messages written before
        stay before); the records go into chunks by the same size rule as :meth:`write`.
        ``rec_len``: the length of each record, which may then lie anywhere in ``buf`` (the file
        gets them in the order given; the compiled engine's /diagnostics records are written after
        the others and take the place of their placeholders without a copy of the rest).
        """
        n = len(rec_off)
        if n == 0:
            return
        rec_off = np.asarray(rec_off, np.int64)
        rec_cid = np.asarray(rec_cid, np.int64)
        rec_ts = np.asarray(rec_ts, np.int64)
        if rec_cid.min() < 0:
            raise ValueError(f"channel ids {sorted(set(rec_cid[rec_cid < 0].tolist()))} were not added")
        per = np.bincount(rec_cid)          # channel ids are small (1, 2, ...): no sort
        cids = np.flatnonzero(per)
        counts = per[cids]
        unknown = [c for c in cids.tolist() if c not in self.counts]
        if unknown:
            raise ValueError(f"channel ids {unknown} were not added")
        self.close_chunk()
        if rec_len is None:     # back to back: the file's layout is the buffer's
            ends = np.append(rec_off[1:], int(len(buf) if nbytes is None else nbytes))
            starts = rec_off
        else:                   # the file's layout: the records one after the other
            rec_len = np.asarray(rec_len, np.int64)
            ends = np.cumsum(rec_len)
            starts = ends - rec_len
        a = 0
        while a < n:
            # the chunk ends after the first record that takes it past the limit (as write())
            b = int(np.searchsorted(ends, starts[a] + self._limit, side="right")) + 1
            b = min(max(b, a + 1), n)
            if rec_len is None:
                pieces = [memoryview(buf[int(rec_off[a]):int(ends[b - 1])])]
            else:               # the runs of records that are contiguous in ``buf``
                cut = (np.flatnonzero(rec_off[a + 1:b] != rec_off[a:b - 1] + rec_len[a:b - 1]) + a + 1).tolist()
                pieces = [memoryview(buf[int(rec_off[i]):int(rec_off[j - 1] + rec_len[j - 1])])
                          for i, j in zip([a, *cut], [*cut, b], strict=True)]
            self._write_chunk(pieces, starts[a:b] - starts[a], rec_cid[a:b], rec_ts[a:b])
            a = b
        for c, k in zip(cids.tolist(), counts.tolist(), strict=True):
            self.counts[c] += k

    # ------------------------------------------------------------------ chunks

    @property
    def span_ns(self) -> tuple[int, int]:
        """(first, last) log time of the messages written, pending ones included; (0, 0) if none."""
        lo, hi = min(self._start, self._t0), max(self._end, self._t1)
        return (lo, hi) if lo != _NO_TIME else (0, 0)

    @property
    def pending_bytes(self) -> int:
        """Bytes in the chunk not yet written to the file."""
        return len(self._chunk)

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._t0, self._t1 = _NO_TIME, 0

    def close_chunk(self) -> None:
        """Write the pending chunk (if any) and its message indexes to the file."""
        if not self._chunk:
            return
        index = self._index
        cids = np.array([c for c in index for _ in index[c]], np.int64)
        pairs = np.array([p for c in index for p in index[c]], np.int64).reshape(-1, 2)
        order = np.argsort(pairs[:, 1], kind="stable")
        chunk = self._chunk
        t0, t1 = self._t0, self._t1
        self._new_chunk()
        if len(pairs):
            self._write_chunk([memoryview(chunk)], pairs[order, 1], cids[order], pairs[order, 0], (t0, t1))
        else:   # declarations only
            self._write_chunk([memoryview(chunk)], np.zeros(0, np.int64), cids, pairs[:, 0], (0, 0))

    def _write_chunk(self, pieces: list[memoryview], offs: np.ndarray, cids: np.ndarray, ts: np.ndarray,
                     span: tuple[int, int] | None = None) -> None:
        """One Chunk of the records ``pieces`` (one after the other; message offsets ``offs`` in
        them), its Message Indexes (channels in order of first appearance) and its Chunk Index entry."""
        f = self._f
        size = sum(len(p) for p in pieces)
        crc = 0
        for p in pieces:
            crc = zlib.crc32(p, crc)
        t0, t1 = span if span is not None else (int(ts.min()), int(ts.max()))
        if len(ts):
            self._start, self._end = min(self._start, t0), max(self._end, t1)
        start = f.tell()
        f.write(_CHUNK_HEAD.pack(OP["chunk"], 8 + 8 + 8 + 4 + 4 + 8 + size, t0, t1, size, crc))
        f.write(_string("") + struct.pack("<Q", size))
        for p in pieces:
            f.write(p)
        end = f.tell()
        # the (log time, offset) pairs grouped by channel, in their order within each (one stable sort)
        order = np.argsort(cids, kind="stable")
        chans, first, count = np.unique(cids[order], return_index=True, return_counts=True)
        pairs = np.empty((len(order), 2), "<u8")
        pairs[:, 0] = ts[order]
        pairs[:, 1] = offs[order]
        offsets = []
        for j in np.argsort(order[first]).tolist():     # channels in order of first appearance
            c, a, m = int(chans[j]), int(first[j]), int(count[j])
            offsets.append(struct.pack("<HQ", c, f.tell()))
            f.write(_INDEX_HEAD.pack(OP["message_index"], 2 + 4 + 16 * m, c, 16 * m))
            f.write(pairs[a:a + m].tobytes())
        self._chunk_index.append(
            struct.pack("<QQQQ", t0, t1, start, end - start) + _U32.pack(10 * len(offsets)) + b"".join(offsets)
            + struct.pack("<Q", f.tell() - end) + _string("") + struct.pack("<QQ", size, size))

    def flush(self) -> None:
        """Close the pending chunk and hand the file to the OS: everything so far survives a SIGKILL."""
        self.close_chunk()
        self._f.flush()

    # ------------------------------------------------------------------ closing

    def close(self) -> None:
        """Pending chunk, Metadata, Data End, summary and Footer. Idempotent."""
        if self.closed:
            return
        self.closed = True
        f = self._f
        self.close_chunk()
        meta_index = []
        for name, body in self._metadata:
            at = f.tell()
            f.write(_record(OP["metadata"], body))
            meta_index.append(struct.pack("<QQ", at, f.tell() - at) + _string(name))
        f.write(_record(OP["data_end"], _U32.pack(0)))
        groups: list[tuple[int, int, int]] = []     # (opcode of the group, start, length)

        def group(op: int, bodies: list[bytes]) -> None:
            at = f.tell()
            for b in bodies:
                f.write(_record(op, b))
            if f.tell() != at:
                groups.append((op, at, f.tell() - at))

        summary_start = f.tell()
        group(OP["schema"], self._schemas)
        group(OP["channel"], self._channels)
        group(OP["chunk_index"], self._chunk_index)
        group(OP["metadata_index"], meta_index)
        stats = struct.pack("<QHIIII", sum(self.counts.values()), len(self._schemas), len(self._channels), 0,
                            len(self._metadata), len(self._chunk_index))
        start, end = self.span_ns
        per_channel = b"".join(struct.pack("<HQ", c, k) for c, k in sorted(self.counts.items()))
        group(OP["statistics"], [stats + struct.pack("<QQ", start, end) + _U32.pack(len(per_channel)) + per_channel])
        offsets_start = f.tell()
        for op, at, length in groups:
            f.write(_record(OP["summary_offset"], struct.pack("<BQQ", op, at, length)))
        f.write(_record(OP["footer"], struct.pack("<QQI", summary_start, offsets_start, 0)) + MAGIC)
        f.close()

    def abort(self) -> None:
        """Close the file as it is (no summary: readable only through recovery)."""
        if not self.closed:
            self.closed = True
            self._f.close()
