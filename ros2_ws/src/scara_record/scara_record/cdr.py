"""Wire messages (scara_common.msgfields) <-> rosbags message objects <-> CDR bytes.

The conversion is generic: ``WireMsg.fields`` mirrors the ROS message structure, and the
field definitions of the ROS 2 Jazzy type store (rosbags ``Stores.ROS2_JAZZY``) say which
fields are nested messages, sequences of messages, primitive arrays (numpy float64 in
rosbags) or scalars. Nothing here knows a topic; all layout decisions live in wire.py.
"""

from __future__ import annotations

import struct
from functools import cache, lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore
from scara_common.msgfields import WireMsg

__all__ = [
    "typestore", "to_rosbags", "from_rosbags", "serialize", "deserialize", "wire_to_cdr", "fields_to_cdr", "msgdef",
]

_NAME, _BASE, _ARRAY, _SEQUENCE = 2, 1, 3, 4  # rosbags Nodetype values

_NP_DTYPES = {
    "float64": np.float64, "float32": np.float32, "int8": np.int8, "uint8": np.uint8, "int16": np.int16,
    "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
    "byte": np.uint8, "char": np.uint8,
}


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The ROS 2 Jazzy type store (common_interfaces definitions)."""
    return get_typestore(Stores.ROS2_JAZZY)


def msgdef(msgtype: str) -> str:
    """Full ros2msg definition text of a type (as stored in bag connections)."""
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


def _build(ts: Typestore, msgtype: str, data: Any) -> Any:
    cls = ts.types[msgtype]
    _, fields = ts.fielddefs[msgtype]
    kwargs = {}
    for name, (kind, spec) in fields:
        v = data[name]
        kind = int(kind)
        if kind == _NAME:
            kwargs[name] = _build(ts, spec, v)
        elif kind in (_ARRAY, _SEQUENCE):
            (ekind, espec), _ = spec
            if int(ekind) == _NAME:
                kwargs[name] = [_build(ts, espec, x) for x in v]
            elif espec[0] == "string":
                kwargs[name] = [str(x) for x in v]
            else:
                kwargs[name] = np.asarray(v, dtype=_NP_DTYPES[espec[0]])
        else:
            kwargs[name] = v
    return cls(**kwargs)


def to_rosbags(msg: WireMsg) -> Any:
    """rosbags message object of a wire message."""
    return _build(typestore(), msg.msgtype, msg.fields)


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_plain(x) for x in obj]
    if hasattr(obj, "__msgtype__"):  # message: its declared fields only (not constants)
        return {k: _plain(getattr(obj, k)) for k in _field_names(obj.__msgtype__)}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


@cache
def _field_names(msgtype: str) -> tuple[str, ...]:
    return tuple(name for name, _ in typestore().fielddefs[msgtype][1])


def from_rosbags(obj: Any) -> dict[str, Any]:
    """``fields`` dict (wire layout: lists of Python floats, nested dicts) of a rosbags message."""
    return _plain(obj)


def serialize(obj: Any) -> bytes:
    """CDR (little endian) bytes of a rosbags message object."""
    return bytes(typestore().serialize_cdr(obj, obj.__msgtype__))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """rosbags message object from CDR bytes."""
    return typestore().deserialize_cdr(data, msgtype)


def wire_to_cdr(msg: WireMsg) -> bytes:
    """CDR bytes of a wire message (fast path, byte-identical to rosbags ``serialize_cdr``)."""
    return fields_to_cdr(msg.msgtype, msg.fields)


# --------------------------------------------------------------------------- direct CDR writer
# Building rosbags objects (numpy arrays per trajectory point) costs ~5x the CDR itself, and
# /scara/pwm + /scara/sensors are written every 0.2 ms, so the engine serialises the wire
# fields directly. Little-endian plain CDR (XCDR1) as ROS 2 uses: alignment relative to the
# byte after the 4-byte encapsulation header, primitive arrays aligned only when non-empty
# (the rosbags rule; tests/test_bag.py checks byte equality against rosbags for every topic).

_SIZE = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4,
         "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}
_FMT = {"bool": "?", "byte": "B", "char": "B", "int8": "b", "uint8": "B", "int16": "h", "uint16": "H",
        "int32": "i", "uint32": "I", "float32": "f", "int64": "q", "uint64": "Q", "float64": "d"}


@cache
def _plan(msgtype: str) -> tuple[tuple[str, str, Any], ...]:
    """(field, kind, spec): kind in "msg", "str", "prim", "seqmsg", "seqstr", "seqprim"."""
    ts = typestore()
    out = []
    for name, (kind, spec) in ts.fielddefs[msgtype][1]:
        kind = int(kind)
        if kind == _NAME:
            out.append((name, "msg", spec))
        elif kind == _BASE:
            out.append((name, "str", None) if spec[0] == "string" else (name, "prim", spec[0]))
        elif kind == _SEQUENCE:
            (ekind, espec), _ = spec
            if int(ekind) == _NAME:
                out.append((name, "seqmsg", espec))
            elif espec[0] == "string":
                out.append((name, "seqstr", None))
            else:
                out.append((name, "seqprim", espec[0]))
        else:
            raise NotImplementedError(f"{msgtype}.{name}: fixed-size arrays are not used on this wire")
    return tuple(out)


def _pad(buf: bytearray, n: int) -> None:
    r = (len(buf) - 4) % n
    if r:
        buf.extend(b"\0" * (n - r))


def _write_str(buf: bytearray, s: str) -> None:
    b = s.encode()
    _pad(buf, 4)
    buf.extend(struct.pack("<I", len(b) + 1))
    buf.extend(b)
    buf.append(0)


def _write_f64_seq(buf: bytearray, v: Any) -> None:
    n = len(v)
    r = (len(buf) - 4) % 4
    if r:
        buf.extend(_ZEROS[4 - r])
    buf.extend(_U32.pack(n))
    if n:
        r = (len(buf) - 4) % 8
        if r:
            buf.extend(_ZEROS[8 - r])
        buf.extend(struct.pack(f"<{n}d", *v))


def _f64_seq_aligned4(buf: bytearray, v: Any) -> None:
    """float64[] when the buffer is already 4-aligned (no padding before the count)."""
    n = len(v)
    buf += _U32.pack(n)
    if n:
        if (len(buf) - 4) & 7:
            buf += b"\0\0\0\0"
        pack = _PACK_D.get(n)
        buf += pack(*v) if pack is not None else struct.pack(f"<{n}d", *v)


def _write_point(buf: bytearray, p: Any) -> None:
    """trajectory_msgs/JointTrajectoryPoint (hot: up to 17 per /scara/pwm message).

    Entered 4-aligned (after the points count or the previous point's Duration), and every
    field ends 4-aligned, so only the doubles can need padding.
    """
    _f64_seq_aligned4(buf, p["positions"])
    _f64_seq_aligned4(buf, p["velocities"])
    _f64_seq_aligned4(buf, p["accelerations"])
    _f64_seq_aligned4(buf, p["effort"])
    t = p["time_from_start"]
    buf += _TIME.pack(t["sec"], t["nanosec"])


@cache
def _names_block(names: tuple[str, ...]) -> bytes:
    """string[] starting 4-aligned, ending 4-aligned (its bytes do not depend on the offset)."""
    b = bytearray(b"\0\0\0\0")
    _pad(b, 4)
    b += _U32.pack(len(names))
    for s in names:
        _write_str(b, s)
    _pad(b, 4)
    return bytes(b[4:])


def _write_joint_state(buf: bytearray, f: Any) -> None:
    """sensor_msgs/JointState (hot: /scara/sensors every tick)."""
    _write(buf, "std_msgs/msg/Header", f["header"])
    _pad(buf, 4)
    names = f["name"]
    buf += _names_block(tuple(names))
    _f64_seq_aligned4(buf, f["position"])
    _f64_seq_aligned4(buf, f["velocity"])
    _f64_seq_aligned4(buf, f["effort"])


def _write_header(buf: bytearray, h: Any) -> None:
    """std_msgs/Header: builtin Time (int32 sec, uint32 nanosec) and the frame_id string."""
    _pad(buf, 4)
    st = h["stamp"]
    buf += _TIME.pack(st["sec"], st["nanosec"])
    fid = h["frame_id"]
    if fid == "":
        buf += b"\x01\0\0\0\0"   # length 1 (the NUL), NUL
    else:
        _write_str(buf, fid)


def _standard_point(p: Any) -> bool:
    """A /scara/pwm point after the first: 4 positions, no velocities, accelerations or effort."""
    return len(p["positions"]) == 4 and not p["velocities"] and not p["accelerations"] and not p["effort"]


def _write_joint_trajectory(buf: bytearray, f: Any) -> None:
    """trajectory_msgs/JointTrajectory (hot: /scara/pwm every tick, up to 17 points).

    A point entered at offset 4 (mod 8) with 4 positions and empty other arrays is the fixed
    56-byte layout ``<I4dIIIiI`` (no padding anywhere) and leaves the offset at 4 (mod 8), so a
    run of such points is packed by one precompiled struct; any other point takes
    :func:`_write_point`.
    """
    _write_header(buf, f["header"])
    _pad(buf, 4)
    buf += _names_block(tuple(f["joint_names"]))
    points = f["points"]
    buf += _U32.pack(len(points))
    n = len(points)
    j = 0
    while j < n:
        if (len(buf) - 4) & 7 == 4 and all(_standard_point(p) for p in points[j:]):
            vals: list[Any] = []
            ext = vals.extend
            for p in points[j:]:
                t = p["time_from_start"]
                ext((4, *p["positions"], 0, 0, 0, t["sec"], t["nanosec"]))
            pack = _PACK_POINTS.get(n - j)
            buf += pack(*vals) if pack is not None else struct.pack("<" + _POINT_FMT * (n - j), *vals)
            return
        _write_point(buf, points[j])
        j += 1


def _write_diagnostic_array(buf: bytearray, f: Any) -> None:
    """diagnostic_msgs/DiagnosticArray (every node's status every 500 ticks): header, status count, per
    status the level byte, name, message, hardware_id and the key/value pairs: every string (and
    count) 4-aligned, as :func:`_write` lays it out, without its per-field dispatch."""
    _write_header(buf, f["header"])
    sts = f["status"]
    _align4_u32(buf, len(sts))
    for st in sts:
        buf.append(st["level"])
        for s in (st["name"], st["message"], st["hardware_id"]):
            b = s.encode()
            _align4_u32(buf, len(b) + 1)
            buf += b
            buf.append(0)
        vals = st["values"]
        _align4_u32(buf, len(vals))
        for kv in vals:
            for s in (kv["key"], kv["value"]):
                b = s.encode()
                _align4_u32(buf, len(b) + 1)
                buf += b
                buf.append(0)


def _align4_u32(buf: bytearray, n: int) -> None:
    pad = (len(buf) - 4) & 3
    if pad:
        buf += _ZEROS[4 - pad]
    buf += _U32.pack(n)


_ZEROS = {k: b"\0" * k for k in range(1, 8)}
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_PACK_D = {n: struct.Struct(f"<{n}d").pack for n in range(1, 9)}
_POINT_FMT = "I4dIIIiI"
_PACK_POINTS = {n: struct.Struct("<" + _POINT_FMT * n).pack for n in range(1, 18)}
_SPECIAL = {
    "std_msgs/msg/Header": _write_header,
    "trajectory_msgs/msg/JointTrajectoryPoint": _write_point,
    "trajectory_msgs/msg/JointTrajectory": _write_joint_trajectory,
    "sensor_msgs/msg/JointState": _write_joint_state,
    "diagnostic_msgs/msg/DiagnosticArray": _write_diagnostic_array,
}


def _write(buf: bytearray, msgtype: str, data: Any) -> None:
    special = _SPECIAL.get(msgtype)
    if special is not None:
        special(buf, data)
        return
    for name, kind, spec in _plan(msgtype):
        v = data[name]
        if kind == "msg":
            _write(buf, spec, v)
        elif kind == "prim":
            _pad(buf, _SIZE[spec])
            buf.extend(struct.pack("<" + _FMT[spec], v))
        elif kind == "str":
            _write_str(buf, v)
        elif kind == "seqprim" and spec == "float64":
            _write_f64_seq(buf, v)
        elif kind == "seqprim":
            n = len(v)
            _pad(buf, 4)
            buf.extend(struct.pack("<I", n))
            if n:
                _pad(buf, _SIZE[spec])
                buf.extend(struct.pack(f"<{n}{_FMT[spec]}", *v))
        elif kind == "seqstr":
            _pad(buf, 4)
            buf.extend(struct.pack("<I", len(v)))
            for s in v:
                _write_str(buf, s)
        else:  # seqmsg
            _pad(buf, 4)
            buf.extend(struct.pack("<I", len(v)))
            for x in v:
                _write(buf, spec, x)


def fields_to_cdr(msgtype: str, fields: Any) -> bytes:
    """CDR bytes (little endian, with encapsulation header) of wire-layout ``fields``."""
    buf = bytearray(b"\x00\x01\x00\x00")
    _write(buf, msgtype, fields)
    return bytes(buf)
