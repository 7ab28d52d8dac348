"""Reading a bag's messages in bulk: the analysis path of summaries, metrics and reports.

:func:`raw_messages` gives every message of the asked topics as (log times, CDR bytes) per topic,
in the order of the file (a topic's messages in publication order). A bag of one uncompressed
MCAP file (what :class:`scara_record.bag.BagWriter` writes) is read straight from its chunks
(every chunk's CRC checked, as rosbags does); any other bag (compressed chunks, several files)
through rosbags' ``Reader``, the same messages.

:func:`joint_state_columns` decodes the sensor_msgs/JointState messages of one topic at once:
when every message has the layout of the first (the same length, names and frame, the same
array sizes; every byte outside the stamp and the float64 values equal to the first message's),
the values are read as one numpy view; otherwise each message goes through rosbags'
deserialiser. The arrays are the same either way (float64 bits, header stamps).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader

from scara_record import cdr
from scara_record.mcap import MAGIC, OP

__all__ = ["raw_messages", "joint_state_columns", "JOINT_STATE"]

JOINT_STATE = "sensor_msgs/msg/JointState"
_REC = struct.Struct("<BQ")          # opcode, record length
_MSG = struct.Struct("<HIQQ")        # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")      # start, end, uncompressed size, uncompressed crc
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")

Messages = dict[str, tuple[np.ndarray, list[bytes]]]


def _string(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _from_mcap(file: Path, wanted: set[str] | None) -> tuple[dict[str, str], dict[str, int], Messages] | None:
    """(types, counts, messages) from the chunks of one uncompressed MCAP file; None if it is not one."""
    data = file.read_bytes()
    if not data.startswith(MAGIC):
        return None
    schemas: dict[int, str] = {}
    channels: dict[int, str] = {}
    types: dict[str, str] = {}
    counts: dict[int, int] = {}
    times: dict[int, list[int]] = {}
    msgs: dict[int, list[bytes]] = {}

    def records(buf: bytes | memoryview, pos: int, end: int, top: bool) -> bool:
        while pos < end:
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            pos = body + length
            if op == OP["message"]:
                cid, _, log_ns, _ = _MSG.unpack_from(buf, body)
                counts[cid] = counts.get(cid, 0) + 1
                if cid in times:
                    times[cid].append(log_ns)
                    msgs[cid].append(bytes(buf[body + 22:pos]))
            elif op == OP["schema"]:
                (sid,) = _U16.unpack_from(buf, body)
                schemas[sid] = _string(buf, body + 2)[0]
            elif op == OP["channel"]:
                cid, sid = struct.unpack_from("<HH", buf, body)
                topic = _string(buf, body + 4)[0]
                if cid not in channels:
                    channels[cid] = topic
                    types[topic] = schemas.get(sid, "")
                    if wanted is None or topic in wanted:
                        times[cid], msgs[cid] = [], []
            elif op == OP["chunk"] and top:
                _, _, size, crc = _CHUNK.unpack_from(buf, body)
                compression, at = _string(buf, body + 28)
                if compression:
                    return False
                (n,) = _U64.unpack_from(buf, at)
                inner = memoryview(buf)[at + 8:at + 8 + n]
                if n != size or (crc and zlib.crc32(inner) != crc):
                    return False
                if not records(inner, 0, n, False):
                    return False
            elif op == OP["footer"] or op == OP["data_end"]:
                return True
        return pos == end

    if not records(data, len(MAGIC), len(data), True):
        return None
    by_topic = {channels[c]: (np.array(times[c], np.int64), msgs[c]) for c in times}
    return types, {channels[c]: counts.get(c, 0) for c in channels}, by_topic


def raw_messages(path: str | Path, topics: Iterable[str] | None = None
                 ) -> tuple[dict[str, str], dict[str, int], Messages]:
    """(topic -> type, topic -> messages in the bag, topic -> (log times ns, CDR bytes)) of the bag
    ``path``; the messages of ``topics`` only (None: all; a topic the bag lacks is left out)."""
    path = Path(path)
    wanted = None if topics is None else set(topics)
    files = sorted(path.glob("*.mcap"))
    if len(files) == 1:
        got = _from_mcap(files[0], wanted)
        if got is not None:
            return got
    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    t: dict[str, list[int]] = {}
    m: dict[str, list[bytes]] = {}
    with Reader(path) as reader:
        for c in reader.connections:
            types[c.topic] = c.msgtype
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for c in conns:
            t.setdefault(c.topic, [])
            m.setdefault(c.topic, [])
        if conns:
            for conn, log_ns, raw in reader.messages(connections=conns):
                t[conn.topic].append(log_ns)
                m[conn.topic].append(bytes(raw))
    return types, counts, {k: (np.array(t[k], np.int64), m[k]) for k in t}


def _align(off: int, n: int) -> int:
    r = (off - 4) % n
    return off + (n - r if r else 0)


def _layout(data: bytes) -> tuple[list[tuple[int, int]], int] | None:
    """[(offset, count)] of position, velocity, effort in a little-endian JointState and its end."""
    if len(data) < 16 or data[:4] != b"\x00\x01\x00\x00":
        return None
    off = 12
    (n,) = _U32.unpack_from(data, off)          # header.frame_id
    off += 4 + n
    off = _align(off, 4)
    (names,) = _U32.unpack_from(data, off)
    off += 4
    for _ in range(names):
        off = _align(off, 4)
        (n,) = _U32.unpack_from(data, off)
        off += 4 + n
    runs = []
    for _ in range(3):
        off = _align(off, 4)
        (n,) = _U32.unpack_from(data, off)
        off += 4
        if n:
            off = _align(off, 8)
        runs.append((off, n))
        off += 8 * n
    return runs, off


def joint_state_columns(msgs: list[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(header stamps ns (N,) int64, position (N, n), velocity (N, m), effort (N, k)) of JointState
    messages (CDR bytes); shapes (0, 0) for an empty list, (N, 0) for empty arrays."""
    if not msgs:
        return np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
    lay = None
    try:
        lay = _layout(msgs[0])
    except struct.error:
        pass
    size = len(msgs[0])
    if lay is not None and lay[1] == size and all(len(x) == size for x in msgs):
        arr = np.frombuffer(b"".join(msgs), np.uint8).reshape(len(msgs), size)
        keep = np.ones(size, bool)
        keep[4:12] = False
        for off, n in lay[0]:
            keep[off:off + 8 * n] = False
        if np.array_equal(arr[:, keep], np.broadcast_to(arr[0, keep], (len(msgs), int(keep.sum())))):
            stamps = arr[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64) * 1_000_000_000 \
                + arr[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
            cols = [arr[:, off:off + 8 * n].copy().view("<f8").reshape(len(msgs), n).astype(np.float64)
                    for off, n in lay[0]]
            return stamps, cols[0], cols[1], cols[2]
    ts = cdr.typestore()
    objs = [ts.deserialize_cdr(x, JOINT_STATE) for x in msgs]
    stamps = np.array([o.header.stamp.sec * 1_000_000_000 + o.header.stamp.nanosec for o in objs], np.int64)

    def stack(name: str) -> np.ndarray:
        rows = [getattr(o, name) for o in objs]
        return np.array(rows, dtype=float).reshape(len(objs), -1)

    return stamps, stack("position"), stack("velocity"), stack("effort")
