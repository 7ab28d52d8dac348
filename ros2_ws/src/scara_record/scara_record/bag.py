"""rosbag2 writer and reader (rosbags 0.11.9, no ROS install needed).

Storage: **MCAP** (rosbag2 format version 9, the Jazzy default), written by
``rosbags.rosbag2.Writer`` with ``StoragePlugin.MCAP``. Every connection carries the full
ros2msg definition and its RIHS01 type hash (so ``ros2 bag info`` / ``ros2 bag play`` and
Foxglove decode it) and the offered QoS profile of docs/interfaces.md (RELIABLE, KEEP_ALL,
VOLATILE; ``/robot_description`` RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL).

Memory stays flat with run length: rosbags' MCAP writer appends messages to a chunk that it
writes to disk every 1 MiB; only a ~100 byte index record per chunk stays in memory.

Interruption: :meth:`BagWriter.close` (run it in ``finally``; the class is a context
manager) writes the MCAP summary/footer and ``metadata.yaml``, so a run stopped by
KeyboardInterrupt / SIGTERM-as-exception leaves a complete bag. If the process dies without
``close()`` (SIGKILL, power loss) the ``.mcap`` has every chunk written so far but no footer
and no metadata.yaml; rosbags cannot open that, but :func:`recover_bag` (and
``mcap recover`` / ``ros2 bag reindex`` after it) rebuilds a readable bag from the complete
chunks (at most the last ~1 MiB of messages is lost).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from importlib.metadata import version
from io import BytesIO, StringIO
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionMode, StoragePlugin
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from ruamel.yaml import YAML
from scara_common.msgfields import STRING, TOPIC_TYPES, WireMsg
from scara_common.records import TOPIC_ROBOT_DESCRIPTION

from scara_record import cdr as messages

__all__ = [
    "BagWriter",
    "STORAGE",
    "qos_for",
    "log_time_from_cdr",
    "read_bag",
    "iter_bag",
    "topic_counts",
    "joint_state_arrays",
    "recover_bag",
]

STORAGE = "mcap"
_REC_HEAD = struct.Struct("<BQHIQQ")      # MCAP message record: op, length, channel, sequence, log, publish time
_CHUNK_HEAD = struct.Struct("<BQQQQIIQ")  # op, length, start, end, uncompressed size, crc, compression "", size
_INDEX_HEAD = struct.Struct("<BQHI")      # message index: op, length, channel, pairs length
_ZERO = QosTime(0, 0)
_INFINITE = QosTime(2147483647, 4294967295)  # rmw "infinite" duration as rosbag2 writes it

_QOS_STREAM = Qos(QosHistory.KEEP_ALL, 0, QosReliability.RELIABLE, QosDurability.VOLATILE, _INFINITE, _INFINITE,
                  QosLiveliness.AUTOMATIC, _INFINITE, False)
_QOS_LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, _INFINITE,
                   _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def qos_for(topic: str) -> Qos:
    """Offered QoS of a topic (docs/interfaces.md, "QoS")."""
    return _QOS_LATCHED if topic == TOPIC_ROBOT_DESCRIPTION else _QOS_STREAM


def log_time_from_cdr(msgtype: str, data: bytes | memoryview) -> int:
    """Bag log time (wire.log_time_ns rule) read straight from CDR bytes, without deserialising.

    Header-first types: header.stamp (the first 8 bytes after the encapsulation header);
    Clock: its clock value (the same 8 bytes); String (/robot_description): 0.
    """
    if msgtype == STRING:
        return 0
    if len(data) < 12:
        raise ValueError(f"{msgtype}: {len(data)} bytes is too short for a CDR message with a stamp")
    endian = "<" if data[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(endian + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


#: per-process caches of what rosbags' ``Writer.add_connection`` derives from constant inputs:
#: (typestore id, msgtype) -> (msgdef, RIHS01 hash); (format version, QoS profiles) -> their YAML
_MSGDEF_CACHE: dict[tuple[int, str], tuple[str, str]] = {}
_QOS_YAML_CACHE: dict[tuple[int, tuple[Qos, ...]], str] = {}
#: the rosbags release whose ``Writer.add_connection`` :func:`_add_connection` reproduces
_ROSBAGS_REPLICATED = "0.11.9"


def _rosbags_version() -> str:
    return version("rosbags")


_REPLICATE = _rosbags_version() == _ROSBAGS_REPLICATED


def _add_connection(writer: Writer, topic: str, msgtype: str, ts: Any, qos: list[Qos]) -> Any:
    """``writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=qos)`` with the
    message definition, type hash and QoS YAML cached across bags (rosbags recomputes them and
    dumps the QoS with ruamel on every call: ~1 ms per connection). The same Connection, schema
    and channel records as rosbags 0.11.9 writes; any other rosbags version takes its own path."""
    if not _REPLICATE:
        return writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=qos)
    if not writer.storage:
        raise WriterError("Bag was not opened.")
    key = (id(ts), msgtype)
    if key not in _MSGDEF_CACHE:
        _MSGDEF_CACHE[key] = (ts.generate_msgdef(msgtype, ros_version=2)[0], ts.hash_rihs01(msgtype))
    msgdef, rihs01 = _MSGDEF_CACHE[key]
    fmt = MessageDefinitionFormat.IDL if msgdef.startswith("=" * 80 + "\nIDL: ") else MessageDefinitionFormat.MSG
    connection = Connection(
        id=len(writer.connections) + 1, topic=topic, msgtype=msgtype, msgdef=MessageDefinition(fmt, msgdef),
        digest=rihs01, msgcount=0,
        ext=ConnectionExtRosbag2(serialization_format="cdr", offered_qos_profiles=list(qos)), owner=writer,
    )
    for conn in writer.connections:
        if conn.topic == connection.topic and conn.msgtype == connection.msgtype and conn.ext == connection.ext:
            raise WriterError(f"Connection can only be added once: {connection!r}.")
    qkey = (writer.version, tuple(qos))
    if qkey not in _QOS_YAML_CACHE:
        dumped = (dump_qos_v9 if writer.version >= 9 else dump_qos_v8)(list(qos))
        if not isinstance(dumped, str):
            stream = StringIO()
            yaml = YAML(typ="safe")
            yaml.default_flow_style = False
            yaml.dump(dumped, stream)
            dumped = stream.getvalue().strip()
        _QOS_YAML_CACHE[qkey] = dumped
    if msgtype not in writer.added_types:
        writer.storage.add_msgtype(connection)
        writer.added_types.add(msgtype)
    writer.storage.add_connection(connection, _QOS_YAML_CACHE[qkey])
    writer.connections.append(connection)
    writer.counts[connection.id] = 0
    return connection


_SENTINEL0 = 987_654_321_000_000_001   # integers no real bag count or time equals; 19 digits
_META_CACHE: dict[Any, tuple[list[str], list[str]] | None] = {}


def _yaml_dump(obj: Any) -> str:
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(obj, Dumper=dumper, default_flow_style=False, sort_keys=False)


def _dump_metadata(info: dict[str, Any]) -> tuple[str, str]:
    """(YAML of ``info``, YAML of ``{"rosbag2_bagfile_information": info}``) as PyYAML dumps them.

    The text of a bag's layout (topics, types, QoS, custom data) is dumped once per process with
    sentinel integers in place of its counts and times, then the integers are put in (PyYAML
    writes a plain int as ``str(int)``; the sentinels are checked to occur exactly once).
    """
    ints = [info["duration"]["nanoseconds"], info["starting_time"]["nanoseconds_since_epoch"],
            info["message_count"], *(t["message_count"] for t in info["topics_with_message_count"]),
            info["files"][0]["duration"]["nanoseconds"],
            info["files"][0]["starting_time"]["nanoseconds_since_epoch"], info["files"][0]["message_count"]]
    if len(info["files"]) != 1 or not all(type(v) is int for v in ints):
        return _yaml_dump(info), _yaml_dump({"rosbag2_bagfile_information": info})
    n = len(ints)
    sent = [_SENTINEL0 + i for i in range(n)]
    tpl = dict(info)
    tpl["duration"] = {"nanoseconds": sent[0]}
    tpl["starting_time"] = {"nanoseconds_since_epoch": sent[1]}
    tpl["message_count"] = sent[2]
    tpl["topics_with_message_count"] = [dict(t, message_count=sent[3 + i])
                                        for i, t in enumerate(info["topics_with_message_count"])]
    tpl["files"] = [dict(info["files"][0], duration={"nanoseconds": sent[n - 3]},
                         starting_time={"nanoseconds_since_epoch": sent[n - 2]}, message_count=sent[n - 1])]
    key = repr(tpl)   # the layout: everything but the integers (all plain str/int/bool/None/list/dict)
    if key not in _META_CACHE:
        parts = []
        for text in (_yaml_dump(tpl), _yaml_dump({"rosbag2_bagfile_information": tpl})):
            pieces, order, rest = [], [], text
            for _ in range(n):
                hits = [(rest.find(str(s)), i) for i, s in enumerate(sent) if str(s) in rest]
                if not hits:
                    break
                pos, i = min(hits)
                pieces.append(rest[:pos])
                order.append(i)
                rest = rest[pos + len(str(sent[i])):]
            if sorted(order) != list(range(n)) or any(text.count(str(s)) != 1 for s in sent):
                parts = None
                break
            parts.append((pieces + [rest], order))
        _META_CACHE[key] = parts  # type: ignore[assignment]
    parts = _META_CACHE[key]
    if parts is None:
        return _yaml_dump(info), _yaml_dump({"rosbag2_bagfile_information": info})
    out = []
    for pieces, order in parts:  # type: ignore[misc]
        buf = [pieces[0]]
        for j, i in enumerate(order):
            buf += (str(ints[i]), pieces[j + 1])
        out.append("".join(buf))
    return out[0], out[1]


class BagWriter:
    """Stream messages into a new rosbag2 (MCAP) directory ``path``.

    ``topics``: topic -> ROS type (``"sensor_msgs/msg/JointState"``); default: every topic of
    docs/interfaces.md. Use as a context manager or call :meth:`close` in ``finally``.
    """

    def __init__(self, path: str | Path, topics: Mapping[str, str] | None = None, *,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self.topics = dict(TOPIC_TYPES if topics is None else topics)
        ts = messages.typestore()
        for topic, msgtype in self.topics.items():
            if msgtype not in ts.types:
                raise ValueError(f"{topic}: unknown message type {msgtype!r}")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        for k, v in (custom_data or {}).items():
            self._writer.set_custom_data(str(k), str(v))
        self._writer.open()
        self._conns = {}
        try:
            for topic, msgtype in self.topics.items():
                self._conns[topic] = _add_connection(self._writer, topic, msgtype, ts, [qos_for(topic)])
        except BaseException:
            self._writer.abort()
            raise
        self.counts = dict.fromkeys(self.topics, 0)
        self.closed = False

    def write(self, msg: WireMsg) -> None:
        """Serialize a wire message and append it at its log time (``msg.stamp_ns``)."""
        if msg.topic not in self._conns:
            raise ValueError(f"{msg.topic}: topic not declared in this bag")
        if self.topics[msg.topic] != msg.msgtype:
            raise ValueError(f"{msg.topic}: type {msg.msgtype} does not match the declared {self.topics[msg.topic]}")
        self._writer.write(self._conns[msg.topic], msg.stamp_ns, messages.wire_to_cdr(msg))
        self.counts[msg.topic] += 1

    def write_raw(self, topic: str, stamp_ns: int | None, data: bytes | memoryview) -> None:
        """Append already serialized CDR bytes (e.g. from an rclpy raw subscription).

        ``stamp_ns`` None: take the log time from the bytes (:func:`log_time_from_cdr`).
        """
        conn = self._conns.get(topic)
        if conn is None:
            raise ValueError(f"{topic}: topic not declared in this bag")
        if stamp_ns is None:
            stamp_ns = log_time_from_cdr(self.topics[topic], data)
        self._writer.write(conn, int(stamp_ns), bytes(data))
        self.counts[topic] += 1

    def channel_id(self, topic: str) -> int:
        """MCAP channel id of a declared topic (the ``cid`` of :meth:`write_records`)."""
        conn = self._conns.get(topic)
        if conn is None:
            raise ValueError(f"{topic}: topic not declared in this bag")
        return int(conn.id)

    def write_many(self, topic: str, stamps_ns: Sequence[int], payloads: Sequence[bytes]) -> None:
        """Append many already serialized CDR messages of one topic at the given log times, in order."""
        cid = self.channel_id(topic)
        if len(stamps_ns) != len(payloads):
            raise ValueError(f"{topic}: {len(stamps_ns)} stamps for {len(payloads)} payloads")
        parts, offs, pos = [], [], 0
        for t, data in zip(stamps_ns, payloads, strict=True):
            t = int(t)
            head = _REC_HEAD.pack(0x05, 22 + len(data), cid, 0, t, t)
            offs.append(pos)
            parts += (head, bytes(data))
            pos += len(head) + len(data)
        n = len(offs)
        self.write_records(np.frombuffer(b"".join(parts), np.uint8), np.array(offs, np.int64),
                           np.full(n, cid, np.int64), np.array([int(t) for t in stamps_ns], np.int64))

    def write_records(self, buf: np.ndarray, rec_off: np.ndarray, rec_cid: np.ndarray, rec_ts: np.ndarray,
                      nbytes: int | None = None) -> None:
        """Append complete MCAP message records (op 0x05, as rosbags writes them) in their order.

        ``buf[:nbytes]`` (uint8) holds the records back to back; ``rec_off`` the offset of each in
        ``buf``, ``rec_cid`` its channel id (:meth:`channel_id`), ``rec_ts`` its log time (ns).
        Messages written before stay before (the pending rosbags chunk is closed first); the
        records go into uncompressed chunks of about 1 MiB with their message indexes, chunk
        index and statistics exactly as rosbags' own MCAP writer keeps them.
        """
        storage = self._writer.storage
        if storage is None or getattr(storage, "compression", None) != "":
            raise ValueError("write_records needs an open, uncompressed MCAP bag")
        n = len(rec_off)
        if n == 0:
            return
        total = int(len(buf) if nbytes is None else nbytes)
        rec_off = np.asarray(rec_off, np.int64)
        rec_cid = np.asarray(rec_cid, np.int64)
        rec_ts = np.asarray(rec_ts, np.int64)
        known = {int(c.id): t for t, c in self._conns.items()}
        cids, counts = np.unique(rec_cid, return_counts=True)
        for c in cids.tolist():
            if c not in known:
                raise ValueError(f"channel id {c} is not a connection of this bag")
        if storage.chunk.bio.tell():
            storage.close_chunk()
        ends = np.append(rec_off[1:], total)
        a = 0
        limit = 1 << 20
        while a < n:
            # the chunk ends after the first record that takes it past 1 MiB (rosbags' rule)
            b = int(np.searchsorted(ends, rec_off[a] + limit, side="right")) + 1
            b = min(max(b, a + 1), n)
            self._write_chunk(buf, rec_off[a:b], ends[b - 1], rec_cid[a:b], rec_ts[a:b])
            a = b
        w = self._writer
        lo, hi = int(rec_ts.min()), int(rec_ts.max())
        storage.message_start_time = min(lo, storage.message_start_time)
        storage.message_end_time = max(hi, storage.message_end_time)
        w.min_timestamp = min(lo, w.min_timestamp)
        w.max_timestamp = max(hi, w.max_timestamp)
        for c, k in zip(cids.tolist(), counts.tolist(), strict=True):
            storage.channel_stats[c] += k
            w.counts[c] += k
            self.counts[known[c]] += k

    def _write_chunk(self, buf: np.ndarray, offs: np.ndarray, end: int, cids: np.ndarray, ts: np.ndarray) -> None:
        """One MCAP chunk (0x06) of the records buf[offs[0]:end], its message indexes (0x07), its index."""
        storage = self._writer.storage
        bio = storage.bio
        start = int(offs[0])
        data = buf[start:int(end)]
        size = len(data)
        t0, t1 = int(ts.min()), int(ts.max())
        chunk_start = bio.tell()
        bio.write(_CHUNK_HEAD.pack(0x06, 8 + 8 + 8 + 4 + 4 + 8 + size, t0, t1, size, 0, 0, size))
        bio.write(memoryview(data))
        chunk_end = bio.tell()
        _, first = np.unique(cids, return_index=True)
        index_offsets = []
        rel = offs - start
        for c in cids[np.sort(first)].tolist():
            sel = cids == c
            m = int(sel.sum())
            pairs = np.empty((m, 2), "<u8")
            pairs[:, 0] = ts[sel]
            pairs[:, 1] = rel[sel]
            index_offsets.append((c, bio.tell()))
            bio.write(_INDEX_HEAD.pack(0x07, 2 + 4 + 16 * m, c, 16 * m))
            bio.write(pairs.tobytes())
        rec = BytesIO()
        rec.write(struct.pack("<QQQQI", t0, t1, chunk_start, chunk_end - chunk_start, len(index_offsets) * 10))
        for c, off in index_offsets:
            rec.write(struct.pack("<HQ", c, off))
        rec.write(struct.pack("<QIQQ", bio.tell() - chunk_end, 0, size, size))
        storage.chunks.append(rec)

    def close_fast(self) -> None:
        """:meth:`close` with metadata.yaml (and the MCAP metadata record) dumped by PyYAML's C
        emitter instead of ruamel (about 1 ms instead of 30): the same metadata mapping as rosbags'
        ``Writer.close`` (uncompressed MCAP only), formatted by another YAML emitter. Idempotent."""
        if self.closed:
            return
        w = self._writer
        if w.compression_mode != CompressionMode.NONE or w.storage is None:
            self.close()
            return
        self.closed = True
        name = w.storage.path.name
        duration = max(0, w.max_timestamp - w.min_timestamp)
        start = w.min_timestamp
        count = sum(w.counts.values())
        dump_qos = dump_qos_v9 if w.version >= 9 else dump_qos_v8
        info = {
            "version": w.version,
            "storage_identifier": w.storage_plugin.name.lower(),
            "relative_file_paths": [name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": x.topic,
                        "type": x.msgtype,
                        "serialization_format": x.ext.serialization_format,
                        "offered_qos_profiles": dump_qos(x.ext.offered_qos_profiles),
                        "type_description_hash": x.digest,
                    },
                    "message_count": w.counts[x.id],
                }
                for x in w.connections
                if isinstance(x.ext, ConnectionExtRosbag2)
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": w.custom_data or None,
            "ros_distro": "rosbags",
        }
        text, meta = _dump_metadata(info)
        w.storage.close(w.version, text.strip())
        w.storage = None
        tmp = w.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(meta, "utf8")
        tmp.replace(w.metapath)

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml. Idempotent."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- reader


def iter_bag(path: str | Path, topics: Iterable[str] | None = None, raw: Iterable[str] = ()
             ) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, log_ns, rosbags message) in log-time order (streaming); messages of the topics
    in ``raw`` come as their CDR bytes, not deserialised."""
    ts = messages.typestore()
    raw = set(raw)
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in set(topics)]
        if not conns:
            return
        for conn, t, data in reader.messages(connections=conns):
            yield conn.topic, t, (data if conn.topic in raw else ts.deserialize_cdr(data, conn.msgtype))


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(log_ns, rosbags message), ...] in log-time order (whole bag in memory)."""
    wanted = None if topics is None else list(topics)
    out: dict[str, list[tuple[int, Any]]] = {}
    with Reader(Path(path)) as reader:
        for c in reader.connections:
            if wanted is None or c.topic in wanted:
                out.setdefault(c.topic, [])
    for topic, t, msg in iter_bag(path, wanted):
        out[topic].append((t, msg))
    return out


def topic_counts(path: str | Path) -> dict[str, int]:
    """Message count per topic from the bag index (no deserialisation)."""
    with Reader(Path(path)) as reader:
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return counts


def joint_state_arrays(path: str | Path, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t_s (N,), position (N, 4), velocity (N, 4), effort (N, 4)) of a JointState topic.

    Empty fields give arrays of shape (N, 0). ``t_s`` is the header stamp in seconds.
    """
    return multi_joint_state_arrays(path, [topic])[topic]


def multi_joint_state_arrays(
    path: str | Path, topics: Iterable[str], others: Iterable[str] = (), on_other: Any = None,
    raw_others: Iterable[str] = (),
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`joint_state_arrays` of several JointState topics in ONE pass over the bag.

    Messages of ``others`` are passed to ``on_other(topic, log_ns, msg)`` in the same pass
    (opening a bag parses its metadata: once is enough); those of ``raw_others`` (a subset of
    ``others``) as their CDR bytes.
    """
    topics = list(topics)
    rows: dict[str, tuple[list, list, list, list]] = {tp: ([], [], [], []) for tp in topics}
    for tp, log_ns, m in iter_bag(path, topics + list(others), raw=raw_others):
        if tp not in rows:
            on_other(tp, log_ns, m)
            continue
        t, pos, vel, eff = rows[tp]
        st = m.header.stamp
        t.append(st.sec * 1_000_000_000 + st.nanosec)
        pos.append(m.position)
        vel.append(m.velocity)
        eff.append(m.effort)

    def stack(r: list[np.ndarray], n: int) -> np.ndarray:
        return np.array(r, dtype=float).reshape(n, -1) if n else np.zeros((0, 4))

    out = {}
    for tp, (t, pos, vel, eff) in rows.items():
        n = len(t)
        out[tp] = (np.array(t, dtype=np.int64) / 1e9, stack(pos, n), stack(vel, n), stack(eff, n))
    return out


# --------------------------------------------------------------------------- recovery


def _records(data: bytes, start: int) -> Iterator[tuple[int, bytes]]:
    pos = start
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if end > len(data):
            return  # truncated record: the process died while writing it
        yield op, data[pos + 9:end]
        pos = end


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def recover_bag(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Rebuild a readable bag ``dst`` from a bag directory whose writer never closed.

    Reads the complete (uncompressed) chunks of ``src``'s .mcap file; returns the message
    count per topic recovered. Types come from the Jazzy type store (the schemas in the
    file name them).
    """
    src = Path(src)
    files = sorted(src.glob("*.mcap"))
    if not files:
        raise ValueError(f"{src}: no .mcap file")
    data = files[0].read_bytes()
    if not data.startswith(b"\x89MCAP0\r\n"):
        raise ValueError(f"{files[0]}: not an MCAP file")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    msgs: list[tuple[int, int, bytes]] = []

    def handle(op: int, body: bytes) -> None:
        if op == 0x03:  # schema
            (sid,) = struct.unpack_from("<H", body, 0)
            name, _ = _string(body, 2)
            schemas[sid] = name
        elif op == 0x04:  # channel
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, _ = _string(body, 4)
            channels[cid] = (topic, schemas.get(sid, ""))
        elif op == 0x05:  # message
            cid, _seq, log_t, _pub_t = struct.unpack_from("<HIQQ", body, 0)
            msgs.append((cid, log_t, body[22:]))

    for op, body in _records(data, 8):
        if op == 0x06:  # chunk
            pos = 8 + 8 + 8 + 4
            compression, pos = _string(body, pos)
            if compression:
                raise ValueError(f"{files[0]}: compressed chunks ({compression}) are not supported")
            (size,) = struct.unpack_from("<Q", body, pos)
            inner = body[pos + 8:pos + 8 + size]
            for iop, ibody in _records(inner, 0):
                handle(iop, ibody)
        else:
            handle(op, body)
    topics = {topic: msgtype for topic, msgtype in channels.values()}
    with BagWriter(dst, topics) as w:
        for cid, t, raw in msgs:
            w.write_raw(channels[cid][0], t, raw)
        return dict(w.counts)
