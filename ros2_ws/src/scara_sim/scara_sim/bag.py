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
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from scara_common.contract import TOPIC_ROBOT_DESCRIPTION
from scara_common.wire import STRING, TOPIC_TYPES, WireMsg

from scara_sim import messages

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
                self._conns[topic] = self._writer.add_connection(
                    topic, msgtype, typestore=ts, offered_qos_profiles=[qos_for(topic)])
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


def iter_bag(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, log_ns, rosbags message) in log-time order (streaming)."""
    ts = messages.typestore()
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in set(topics)]
        if not conns:
            return
        for conn, t, raw in reader.messages(connections=conns):
            yield conn.topic, t, ts.deserialize_cdr(raw, conn.msgtype)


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
    t, pos, vel, eff = [], [], [], []
    for _, _, m in iter_bag(path, [topic]):
        st = m.header.stamp
        t.append(st.sec * 1_000_000_000 + st.nanosec)
        pos.append(m.position)
        vel.append(m.velocity)
        eff.append(m.effort)
    n = len(t)

    def stack(rows: list[np.ndarray]) -> np.ndarray:
        return np.array(rows, dtype=float).reshape(n, -1) if n else np.zeros((0, 4))

    return np.array(t, dtype=np.int64) / 1e9, stack(pos), stack(vel), stack(eff)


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
