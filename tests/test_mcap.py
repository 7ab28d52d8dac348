"""The MCAP writer (scara_record.mcap) against the spec and against rosbags' own writer.

A bag written by :class:`scara_record.bag.BagWriter` reads back through rosbags' public
``Reader`` exactly as the same messages written by rosbags' public ``Writer`` do (connections,
definitions, type hashes, QoS, messages, times); the file's records are walked independently
here: chunk CRCs, message indexes, chunk indexes, statistics and summary offsets all point where
the spec says they must.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from scara_common import msgfields as wire
from scara_common.msgfields import TOPIC_TYPES
from scara_common.records import TOPIC_CLOCK, TOPIC_SENSORS, Sensors
from scara_record import cdr as messages
from scara_record.bag import BagWriter, qos_for
from scara_record.mcap import MAGIC, MESSAGE_HEADER, OP


def _messages(n: int) -> list[tuple[str, int, bytes]]:
    out = []
    for k in range(n):
        out.append((TOPIC_SENSORS, k * 200_000, messages.wire_to_cdr(
            wire.encode_sensors(Sensors(k, (k, -k, 2 * k, 7), (1, 2, 3, 4))))))
        if k % 8 == 0:
            out.append((TOPIC_CLOCK, k * 200_000, messages.wire_to_cdr(wire.encode_clock(k))))
    return out


def _read(path: Path) -> tuple[list, list, dict]:
    with Reader(path) as r:
        conns = [(c.topic, c.msgtype, c.msgdef.data, c.digest, c.ext.offered_qos_profiles, c.msgcount)
                 for c in r.connections]
        msgs = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
        meta = {"duration": r.duration, "start": r.start_time, "end": r.end_time, "count": r.message_count}
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    info.pop("ros_distro")    # the writer's name
    return conns, msgs, meta | {"metadata.yaml": info}


def test_reads_back_as_rosbags_own_writer(tmp_path: Path) -> None:
    msgs = _messages(9000)          # > 1 MiB: several chunks
    (tmp_path / "ref").mkdir()
    ref = Writer(tmp_path / "ref" / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
    ref.set_custom_data("engine", "x")
    ref.open()
    ts = messages.typestore()
    conns = {t: ref.add_connection(t, m, typestore=ts, offered_qos_profiles=[qos_for(t)])
             for t, m in TOPIC_TYPES.items()}
    for topic, t, data in msgs:
        ref.write(conns[topic], t, data)
    ref.close()
    with BagWriter(tmp_path / "ours" / "bag", custom_data={"engine": "x"}) as w:
        for topic, t, data in msgs:
            w.write_raw(topic, t, data)
    assert _read(tmp_path / "ours" / "bag") == _read(tmp_path / "ref" / "bag")


def test_records_path_equals_the_message_path(tmp_path: Path) -> None:
    """write_records (the compiled engine's bulk path) and write (one message) give the same bag."""
    msgs = _messages(9000)
    with BagWriter(tmp_path / "one" / "bag") as w:
        w.write_raw(TOPIC_CLOCK, 0, msgs[1][2])       # something pending before the records
        for topic, t, data in msgs:
            w.write_raw(topic, t, data)
    with BagWriter(tmp_path / "bulk" / "bag") as w:
        w.write_raw(TOPIC_CLOCK, 0, msgs[1][2])
        parts, off, cid, ts, pos = [], [], [], [], 0
        for topic, t, data in msgs:
            rec = MESSAGE_HEADER.pack(OP["message"], 22 + len(data), w.channel_id(topic), 0, t, t) + data
            parts.append(rec)
            off.append(pos)
            cid.append(w.channel_id(topic))
            ts.append(t)
            pos += len(rec)
        w.write_records(np.frombuffer(b"".join(parts), np.uint8), np.array(off), np.array(cid), np.array(ts))
    assert _read(tmp_path / "bulk" / "bag") == _read(tmp_path / "one" / "bag")
    _walk(tmp_path / "bulk" / "bag" / "bag.mcap")


def test_records_anywhere_in_the_buffer(tmp_path: Path) -> None:
    """write_records with rec_len: records that lie anywhere in the buffer (here every 7th one after
    the others, as the compiled engine's diagnostics) give the file of the same records back to back."""
    msgs = _messages(9000)
    files = {}
    for name, moved in (("back_to_back", False), ("moved", True)):
        with BagWriter(tmp_path / name / "bag") as w:
            recs = [MESSAGE_HEADER.pack(OP["message"], 22 + len(data), w.channel_id(topic), 0, t, t) + data
                    for topic, t, data in msgs]
            n = len(recs)
            layout = [i for i in range(n) if i % 7] + [i for i in range(n) if i % 7 == 0] if moved else range(n)
            off = np.zeros(n, np.int64)
            pos = 0
            for i in layout:
                off[i] = pos
                pos += len(recs[i])
            buf = np.frombuffer(b"".join(recs[i] for i in layout), np.uint8)
            cid, ts = np.array([w.channel_id(m[0]) for m in msgs]), np.array([m[1] for m in msgs])
            if moved:
                w.write_records(buf, off, cid, ts, rec_len=np.array([len(r) for r in recs]))
            else:
                w.write_records(buf, off, cid, ts)
        files[name] = (tmp_path / name / "bag" / "bag.mcap").read_bytes()
    assert files["moved"] == files["back_to_back"]
    assert _read(tmp_path / "moved" / "bag")[1] == [(topic, t, data) for topic, t, data in msgs]
    _walk(tmp_path / "moved" / "bag" / "bag.mcap")


def _records(data: bytes, pos: int, end: int) -> list[tuple[int, int, bytes]]:
    out = []
    while pos < end:
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, data[pos + 9:pos + 9 + n]))
        pos += 9 + n
    assert pos == end
    return out


def _walk(path: Path) -> None:
    """Check every index of the file against the records it points to (MCAP spec, version 0)."""
    data = path.read_bytes()
    assert data[:8] == MAGIC and data[-8:] == MAGIC
    op, n = struct.unpack_from("<BQ", data, len(data) - 8 - 29)
    assert (op, n) == (OP["footer"], 20)
    summary_start, offsets_start, _crc = struct.unpack_from("<QQI", data, len(data) - 8 - 20)
    top = _records(data, 8, summary_start)
    assert top[0][0] == OP["header"] and top[-1][0] == OP["data_end"]
    chunks = {pos: body for op, pos, body in top if op == OP["chunk"]}
    seen: dict[int, int] = {}
    for body in chunks.values():
        t0, t1, size, crc = struct.unpack_from("<QQQI", body, 0)
        (clen,) = struct.unpack_from("<I", body, 28)
        (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
        inner = body[40 + clen:40 + clen + rlen]
        assert clen == 0 and rlen == size == len(inner) and crc == zlib.crc32(inner)
        for op, _, rec in _records(inner, 0, len(inner)):
            if op == OP["message"]:
                c, _seq, lt, pt = struct.unpack_from("<HIQQ", rec, 0)
                assert t0 <= lt <= t1 and lt == pt
                seen[c] = seen.get(c, 0) + 1
    # the summary: its groups, the statistics and the chunk indexes
    groups = {struct.unpack_from("<B", b, 0)[0]: struct.unpack_from("<QQ", b, 1)
              for op, _, b in _records(data, offsets_start, len(data) - 8 - 29) if op == OP["summary_offset"]}
    for op, (at, length) in groups.items():
        assert {o for o, _, _ in _records(data, at, at + length)} == {op}
    (stats,) = [b for _, _, b in _records(data, *_span(groups[OP["statistics"]]))]
    total, _, nch, _, _, nchunks = struct.unpack_from("<QHIIII", stats, 0)
    assert total == sum(seen.values()) and nchunks == len(chunks)
    (mlen,) = struct.unpack_from("<I", stats, 42)
    per = dict(struct.iter_unpack("<HQ", stats[46:46 + mlen]))
    assert {c: k for c, k in per.items() if k} == seen and len(per) == nch
    for _, _, ci in _records(data, *_span(groups[OP["chunk_index"]])):
        _, _, start, length, olen = struct.unpack_from("<QQQQI", ci, 0)
        assert start in chunks and len(chunks[start]) + 9 == length
        chunk_msgs = {p: rec for op, p, rec in _records(_inner(chunks[start]), 0, len(_inner(chunks[start])))
                      if op == OP["message"]}
        for c, at in struct.iter_unpack("<HQ", ci[36:36 + olen]):
            op, n = struct.unpack_from("<BQ", data, at)
            assert op == OP["message_index"]
            ch, plen = struct.unpack_from("<HI", data, at + 9)
            assert ch == c
            for t, p in struct.iter_unpack("<QQ", data[at + 15:at + 15 + plen]):
                assert struct.unpack_from("<HIQ", chunk_msgs[p], 0)[::2] == (c, t)


def _span(g: tuple[int, int]) -> tuple[int, int]:
    return g[0], g[0] + g[1]


def _inner(body: bytes) -> bytes:
    (clen,) = struct.unpack_from("<I", body, 28)
    (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
    return body[40 + clen:40 + clen + rlen]


def test_every_index_points_at_its_records(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as w:
        for topic, t, data in _messages(9000):
            w.write_raw(topic, t, data)
    _walk(tmp_path / "b" / "b.mcap")


def test_an_empty_bag_is_valid(tmp_path: Path) -> None:
    BagWriter(tmp_path / "e").close()
    _walk(tmp_path / "e" / "e.mcap")
    conns, msgs, meta = _read(tmp_path / "e")
    assert len(conns) == len(TOPIC_TYPES) and msgs == [] and meta["count"] == 0


def test_a_damaged_chunk_is_refused(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "d") as w:
        for topic, t, data in _messages(100):
            w.write_raw(topic, t, data)
    f = tmp_path / "d" / "d.mcap"
    raw = bytearray(f.read_bytes())
    raw[raw.index(b"\x05", 200) + 40] ^= 0xFF     # a byte inside a message record of the chunk
    f.write_bytes(bytes(raw))
    with pytest.raises(Exception, match="(?i)checksum"), Reader(tmp_path / "d") as r:   # noqa: PT012
        for _ in r.messages():
            pass
