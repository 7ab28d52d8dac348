"""rosbag2 bags: written by :class:`BagWriter` (on scara_record.mcap), read through rosbags' public
``Reader`` (no ROS install needed).

Storage: **MCAP** (rosbag2 format version 9, the Jazzy default). Every channel carries the full
ros2msg definition of its type, its RIHS01 type hash (metadata.yaml; so ``ros2 bag info`` /
``ros2 bag play`` and Foxglove decode it) and the offered QoS profile of docs/interfaces.md
(RELIABLE, KEEP_ALL, VOLATILE; ``/robot_description`` RELIABLE, KEEP_LAST 1, TRANSIENT_LOCAL).

Memory stays flat with run length: messages go into a chunk that is written to the file at
1 MiB; only a ~100 byte index per chunk stays in memory.

Interruption: :meth:`BagWriter.close` (run it in ``finally``; the class is a context
manager) writes the MCAP summary/footer and ``metadata.yaml``, so a run stopped by
KeyboardInterrupt / SIGTERM-as-exception leaves a complete bag. If the process dies without
``close()`` (SIGKILL, power loss) the ``.mcap`` has every chunk written so far
(:meth:`BagWriter.flush` writes the pending one) but no footer and no metadata.yaml; rosbags
cannot open that, but :func:`recover_bag` (or ``mcap recover`` / ``ros2 bag reindex``) rebuilds
a readable bag from the complete chunks (at most the last ~1 MiB of messages is lost).
"""

from __future__ import annotations

import functools
import re
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader
from scara_common.msgfields import STRING, TOPIC_TYPES, WireMsg
from scara_common.records import TOPIC_ROBOT_DESCRIPTION

from scara_record import cdr as messages
from scara_record import fastread
from scara_record.mcap import McapWriter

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
try:
    _VERSION = version("scara_record")
except PackageNotFoundError:   # run from the source tree without an install
    _VERSION = "source"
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


def _qos_dict(q: Qos) -> dict[str, Any]:
    """A QoS profile as rosbag2 (format 9) writes it in metadata.yaml and the channel metadata."""
    def dur(t: QosTime) -> dict[str, int]:
        return {"sec": t.sec, "nsec": t.nsec}

    return {"history": q.history.name.lower(), "depth": q.depth, "reliability": q.reliability.name.lower(),
            "durability": q.durability.name.lower(), "deadline": dur(q.deadline), "lifespan": dur(q.lifespan),
            "liveliness": q.liveliness.name.lower(), "liveliness_lease_duration": dur(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": q.avoid_ros_namespace_conventions}


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)   # libyaml's emitter where PyYAML has it
_SCHEMAS: dict[str, tuple[str, str, str]] = {}   # msgtype -> (encoding, definition, RIHS01 hash), per process


def _yaml_dump(obj: Any) -> str:
    """``yaml.dump(obj, default_flow_style=False)``: by :func:`_block_yaml` (the same text, ~20x faster
    than PyYAML's Python representer) where it applies, else by PyYAML."""
    try:
        return _block_yaml(obj)
    except _NotPlain:
        return yaml.dump(obj, Dumper=_DUMPER, default_flow_style=False)


class _NotPlain(Exception):
    """A value :func:`_block_yaml` does not write: PyYAML does."""


_PLAIN = re.compile(r"[A-Za-z_/][A-Za-z0-9_/.\-]*")
_YAML_RESOLVER = yaml.resolver.Resolver()
_STR_TAG = "tag:yaml.org,2002:str"


@functools.cache
def _plain(s: str) -> str:
    """A string PyYAML writes plain (unquoted): a name, path or hash that no YAML 1.1 rule reads as
    anything but a string; '' for the empty string; any other string is :class:`_NotPlain`."""
    if s == "":
        return "''"
    if _PLAIN.fullmatch(s) and _YAML_RESOLVER.resolve(yaml.ScalarNode, s, (True, False)) == _STR_TAG:
        return s
    raise _NotPlain(s)


def _scalar(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return _plain(v)
    if isinstance(v, (dict, list)) and not v:
        return "{}" if isinstance(v, dict) else "[]"
    raise _NotPlain(repr(v))


def _block_map(d: dict[str, Any], indent: int, out: list[str], first: str | None = None) -> None:
    # PyYAML's block style: keys sorted, mappings indented by 2, sequences not indented in a
    # mapping ("- " at the key's column), a mapping in a sequence item starts after its "- "
    pad = " " * indent
    for i, k in enumerate(sorted(d)):
        if not isinstance(k, str):
            raise _NotPlain(repr(k))
        lead = first if i == 0 and first is not None else pad
        v = d[k]
        if isinstance(v, dict) and v:
            out.append(f"{lead}{_plain(k)}:\n")
            _block_map(v, indent + 2, out)
        elif isinstance(v, list) and v:
            out.append(f"{lead}{_plain(k)}:\n")
            for item in v:
                if isinstance(item, dict) and item:
                    _block_map(item, indent + 2, out, first=pad + "- ")
                elif isinstance(item, list) and item:
                    raise _NotPlain(repr(item))
                else:
                    out.append(f"{pad}- {_scalar(item)}\n")
        else:
            out.append(f"{lead}{_plain(k)}: {_scalar(v)}\n")


def _block_yaml(obj: Any) -> str:
    """The YAML text PyYAML's ``dump(obj, default_flow_style=False)`` gives for a non-empty mapping of
    mappings, lists (of mappings or scalars), ints, bools, None and plain strings (:func:`_plain`), written
    directly; :class:`_NotPlain` for anything else."""
    if not (isinstance(obj, dict) and obj):
        raise _NotPlain(repr(obj))
    out: list[str] = []
    _block_map(obj, 0, out)
    return "".join(out)


@functools.cache
def _qos_yaml(latched: bool) -> str:
    """The ``offered_qos_profiles`` channel metadata of a topic (the same two texts in every bag)."""
    return _yaml_dump([_qos_dict(_QOS_LATCHED if latched else _QOS_STREAM)]).strip()


def _schema(msgtype: str) -> tuple[str, str, str]:
    """(schema encoding, ros2msg/ros2idl definition, RIHS01 type hash) of ``msgtype`` from the
    Jazzy type store (what ``ros2 bag`` and Foxglove decode the messages with)."""
    if msgtype not in _SCHEMAS:
        ts = messages.typestore()
        msgdef = ts.generate_msgdef(msgtype, ros_version=2)[0]
        enc = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
        _SCHEMAS[msgtype] = (enc, msgdef, ts.hash_rihs01(msgtype))
    return _SCHEMAS[msgtype]


class BagWriter:
    """Stream messages into a new rosbag2 directory ``path`` (format 9, MCAP storage written by
    :class:`scara_record.mcap.McapWriter`).

    ``topics``: topic -> ROS type (``"sensor_msgs/msg/JointState"``); default: every topic of
    docs/interfaces.md. ``custom_data``: the bag's custom data (metadata.yaml). Use as a context
    manager or call :meth:`close` in ``finally``.
    """

    def __init__(self, path: str | Path, topics: Mapping[str, str] | None = None, *,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self.topics = dict(TOPIC_TYPES if topics is None else topics)
        ts = messages.typestore()
        for topic, msgtype in self.topics.items():
            if msgtype not in ts.types:
                raise ValueError(f"{topic}: unknown message type {msgtype!r}")
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.path.mkdir(parents=True)
        self._mcap = McapWriter(self.path / f"{self.path.name}.mcap", library=f"scara_record {_VERSION}")
        try:
            schema_ids: dict[str, int] = {}
            self._cid: dict[str, int] = {}
            self._qos: dict[str, list[dict[str, Any]]] = {}
            for topic, msgtype in self.topics.items():
                enc, msgdef, _ = _schema(msgtype)
                if msgtype not in schema_ids:
                    schema_ids[msgtype] = self._mcap.add_schema(msgtype, enc, msgdef)
                self._qos[topic] = [_qos_dict(qos_for(topic))]
                self._cid[topic] = self._mcap.add_channel(
                    topic, schema_ids[msgtype], "cdr",
                    {"offered_qos_profiles": _qos_yaml(qos_for(topic) is _QOS_LATCHED)})
        except BaseException:
            self._mcap.abort()
            raise
        self.closed = False

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {t: self._mcap.counts[c] for t, c in self._cid.items()}

    def write(self, msg: WireMsg) -> None:
        """Serialize a wire message and append it at its log time (``msg.stamp_ns``)."""
        cid = self._cid.get(msg.topic)
        if cid is None:
            raise ValueError(f"{msg.topic}: topic not declared in this bag")
        if self.topics[msg.topic] != msg.msgtype:
            raise ValueError(f"{msg.topic}: type {msg.msgtype} does not match the declared {self.topics[msg.topic]}")
        self._mcap.write(cid, msg.stamp_ns, messages.wire_to_cdr(msg))

    def write_raw(self, topic: str, stamp_ns: int | None, data: bytes | memoryview) -> None:
        """Append already serialized CDR bytes (e.g. from an rclpy raw subscription).

        ``stamp_ns`` None: take the log time from the bytes (:func:`log_time_from_cdr`).
        """
        cid = self._cid.get(topic)
        if cid is None:
            raise ValueError(f"{topic}: topic not declared in this bag")
        if stamp_ns is None:
            stamp_ns = log_time_from_cdr(self.topics[topic], data)
        self._mcap.write(cid, int(stamp_ns), data)

    def channel_id(self, topic: str) -> int:
        """MCAP channel id of a declared topic (the ``rec_cid`` of :meth:`write_records`)."""
        cid = self._cid.get(topic)
        if cid is None:
            raise ValueError(f"{topic}: topic not declared in this bag")
        return cid

    def write_records(self, buf: np.ndarray, rec_off: np.ndarray, rec_cid: np.ndarray, rec_ts: np.ndarray,
                      nbytes: int | None = None, rec_len: np.ndarray | None = None) -> None:
        """Append complete MCAP Message records in their order
        (:meth:`scara_record.mcap.McapWriter.write_records`; ``rec_cid`` from :meth:`channel_id`)."""
        self._mcap.write_records(buf, rec_off, rec_cid, rec_ts, nbytes, rec_len)

    @property
    def pending_bytes(self) -> int:
        """Bytes of messages not yet in the file (at most one ~1 MiB chunk)."""
        return self._mcap.pending_bytes

    def flush(self) -> None:
        """Write the pending chunk and flush the file: a SIGKILL from here on loses nothing written."""
        self._mcap.flush()

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` of the messages written so far (metadata.yaml)."""
        m = self._mcap
        count = sum(m.counts.values())
        start, end = m.span_ns
        duration = end - start
        name = m.path.name
        return {
            "version": 9,
            "storage_identifier": STORAGE,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t, "type": self.topics[t], "serialization_format": "cdr",
                                    "offered_qos_profiles": self._qos[t],
                                    "type_description_hash": _schema(self.topics[t])[2]},
                 "message_count": m.counts[c]}
                for t, c in self._cid.items()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [name],
            "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": self.custom_data or None,
            "ros_distro": "jazzy",
        }

    def close(self) -> None:
        """Write the MCAP summary (with the rosbag2 metadata record) and metadata.yaml. Idempotent."""
        if self.closed:
            return
        self.closed = True
        info = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _yaml_dump(info).strip()})
        self._mcap.close()
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        tmp.write_text(_yaml_dump({"rosbag2_bagfile_information": info}), "utf8")
        tmp.replace(meta)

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
    others = [o for o in others if o not in topics]
    raw_set = set(raw_others)
    types, _, got = fastread.raw_messages(path, topics + others)
    ts = messages.typestore()
    merged = [(int(t), i, tp, data) for tp in others if tp in got
              for i, (t, data) in enumerate(zip(got[tp][0].tolist(), got[tp][1], strict=True))]
    merged.sort(key=lambda r: r[0])   # log-time order across the topics (stable: publication order)
    for t, _, tp, data in merged:
        on_other(tp, t, data if tp in raw_set else ts.deserialize_cdr(data, types[tp]))

    def four(a: np.ndarray, n: int) -> np.ndarray:
        return a if n else np.zeros((0, 4))

    out = {}
    for tp in topics:
        stamps, pos, vel, eff = fastread.joint_state_columns(got[tp][1] if tp in got else [])
        n = len(stamps)
        out[tp] = (stamps / 1e9, four(pos, n), four(vel, n), four(eff, n))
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
            (crc,) = struct.unpack_from("<I", body, 24)
            compression, pos = _string(body, 8 + 8 + 8 + 4)
            if compression:
                raise ValueError(f"{files[0]}: compressed chunks ({compression}) are not supported")
            (size,) = struct.unpack_from("<Q", body, pos)
            inner = body[pos + 8:pos + 8 + size]
            if crc and zlib.crc32(inner) != crc:
                break   # damaged: what follows is not trusted either
            for iop, ibody in _records(inner, 0):
                handle(iop, ibody)
        else:
            handle(op, body)
    topics = {topic: msgtype for topic, msgtype in channels.values()}
    with BagWriter(dst, topics) as w:
        for cid, t, raw in msgs:
            w.write_raw(channels[cid][0], t, raw)
        return dict(w.counts)
