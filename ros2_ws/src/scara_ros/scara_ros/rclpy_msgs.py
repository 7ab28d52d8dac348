"""scara_common.msgfields messages <-> rclpy message objects, and CDR stamp peeking.

Publishing: :func:`to_msg` fills an rclpy message from ``WireMsg.fields`` (nested dicts and
lists mirroring the ``.msg`` structure), generically. Subscribing needs no conversion:
the wire decoders (``wire.decode_sensors`` ...) read attributes of rclpy messages
directly (``header.stamp.sec``, ``array.array`` fields).

The recorder never deserializes: Fast DDS delivers plain CDR with zeroed padding, byte-equal
to ``scara_record.cdr.fields_to_cdr`` of the same fields (checked in tests/test_ros_*), and
``scara_record.bag.BagWriter.write_raw`` reads the log time from the bytes. (Beware:
``rclpy.serialization.serialize_message`` leaves padding bytes uninitialised and appends
trailing bytes; never use it to produce bag payloads.)
"""

from __future__ import annotations

import importlib
import math
import struct
from functools import cache
from typing import Any

from scara_common.msgfields import TOPIC_TYPES, WireMsg
from scara_common.records import TOPIC_PWM, TOPIC_SENSORS
from scara_common.timebase import TICK_NS

__all__ = ["msg_class", "to_msg", "fill", "topic_class", "stamp_tick", "to_cdr", "cdr_stamp_tick", "pwm_from_cdr",
           "sensors_from_cdr"]

@cache
def msg_class(msgtype: str) -> type:
    """rclpy class of ``pkg/msg/Name``."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def topic_class(topic: str) -> type:
    """rclpy class of a contract topic."""
    return msg_class(TOPIC_TYPES[topic])


@cache
def _layout(cls: type) -> dict[str, tuple[str, type | None]]:
    """field -> (kind, element class) with kind in msg, seqmsg, octet, plain."""
    out: dict[str, tuple[str, type | None]] = {}
    for (name, typ), slot in zip(cls.get_fields_and_field_types().items(), cls.SLOT_TYPES, strict=True):
        value_type = getattr(slot, "value_type", None)
        if value_type is not None and hasattr(value_type, "namespaces"):
            ns = value_type.namespaces
            out[name] = ("seqmsg", msg_class(f"{ns[0]}/{ns[1]}/{value_type.name}"))
        elif hasattr(slot, "namespaces"):
            out[name] = ("msg", None)
        elif typ == "octet":
            out[name] = ("octet", None)
        else:
            out[name] = ("plain", None)
    return out


def fill(msg: Any, fields: dict[str, Any]) -> Any:
    """Set ``msg``'s fields from a wire ``fields`` mapping (recursively); returns ``msg``."""
    layout = _layout(type(msg))
    for name, v in fields.items():
        kind, elem = layout[name]
        if kind == "msg":
            fill(getattr(msg, name), v)
        elif kind == "seqmsg":
            setattr(msg, name, [fill(elem(), x) for x in v])  # type: ignore[misc]
        elif kind == "octet":
            setattr(msg, name, bytes([v]) if isinstance(v, int) else v)
        else:
            setattr(msg, name, v)
    return msg


def to_msg(w: WireMsg) -> Any:
    """A new rclpy message of a wire message."""
    return fill(msg_class(w.msgtype)(), w.fields)


def stamp_tick(msg: Any) -> int:
    """Tick of an rclpy message's ``header.stamp`` (cheap pre-check before a full decode)."""
    st = msg.header.stamp
    return (st.sec * 1_000_000_000 + st.nanosec) // TICK_NS


# --------------------------------------------------------------------------- CDR fast paths
# The hot control-path messages travel as CDR bytes: the publisher writes them with
# scara_record.cdr.fields_to_cdr (the in-process engine's bytes; rclpy's to_msg + serialisation
# of a 17-point /scara/pwm costs ~170 us, this ~17 us) and the plant / controllers read them
# from raw subscriptions with the parsers below (rclpy deserialisation + wire.decode_pwm of a
# 17-point message ~250 us, this ~20 us). The parsers accept exactly the layout the encoder
# writes; anything else (another layout, an invalid value) takes the reference path
# (rclpy deserialisation + scara_common.msgfields.decode_*), which gives the same record or raises
# the same error. Results equal the reference decoders' (tests/test_tickstats.py); PWM rows are
# the canonical ``wire.BRIDGE_ROWS`` objects.

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_POINT = struct.Struct("<I4dIIIiI")        # 4 positions, no velocities/accelerations/effort, Duration
_JS44 = struct.Struct("<I4dII4d")          # position[4], velocity[0], effort[4] entered at offset 4 (mod 8)
_JS44_ALIGNED = struct.Struct("<I4x4dII4d")  # the same entered at offset 0 (mod 8): pad before the doubles
_NS_PER_S = 1_000_000_000


@cache
def _names_cdr(names: tuple[str, ...]) -> bytes:
    from scara_record.cdr import _names_block

    return _names_block(names)


def to_cdr(w: WireMsg) -> bytes:
    """CDR bytes (with encapsulation header) of a wire message: the engine's serialisation."""
    from scara_record.cdr import fields_to_cdr

    return fields_to_cdr(w.msgtype, w.fields)


def cdr_stamp_tick(data: bytes) -> int | None:
    """Tick of the ``header.stamp`` at the start of a little-endian CDR message; None if off the grid."""
    sec, nsec = _TIME.unpack_from(data, 4)
    ns = sec * _NS_PER_S + nsec
    if data[1] != 1 or ns < 0 or ns % TICK_NS or nsec >= _NS_PER_S:
        return None
    return ns // TICK_NS


def _header_end(data: bytes, names: tuple[str, ...]) -> int | None:
    """Offset after header (empty frame_id) and the name block, or None if the layout differs."""
    if data[:4] != b"\x00\x01\x00\x00" or data[12:17] != b"\x01\x00\x00\x00\x00":
        return None
    block = _names_cdr(names)
    if data[20:20 + len(block)] != block:
        return None
    return 20 + len(block)


def pwm_from_cdr(data: bytes) -> Any:
    """``wire.decode_pwm`` of a /scara/pwm CDR payload (the reference path for any other layout)."""
    from scara_common import msgfields as wire

    rec = pwm_from_cdr_fast(data)
    if rec is None:
        rec = wire.decode_pwm(_deserialize(data, TOPIC_PWM))
    return rec


def pwm_from_cdr_fast(data: bytes) -> Any:
    """The fast parser of :func:`pwm_from_cdr` alone (no rclpy): the ``wire.PwmSchedule``, or None
    for a layout it does not take (then decode the deserialised message with ``wire.decode_pwm``)."""
    from scara_common import msgfields as wire

    return _pwm_fast(data, wire)


def _pwm_fast(data: bytes, wire: Any) -> Any:
    tick = cdr_stamp_tick(data)
    pos = _header_end(data, tuple(wire.JOINT_NAMES))
    if tick is None or pos is None:
        return None
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if not 1 <= n <= wire.MAX_FTI:
        return None
    rows = wire.BRIDGE_ROWS
    starts, states = [], []
    duty: tuple[float, ...] = ()
    j = 0
    try:
        while j < n:
            if (pos - 4) & 7 == 4 and len(data) - pos == _POINT.size * (n - j):
                vals = struct.unpack_from("<" + "I4dIIIiI" * (n - j), data, pos)
                for i in range(0, len(vals), 10):
                    cnt, a, b, c, d, nv, na, ne, sec, nsec = vals[i:i + 10]
                    row = rows.get((a, b, c, d))
                    if cnt != 4 or nv or na or ne or sec or row is None:
                        return None
                    starts.append(nsec)
                    states.append(row)
                pos = len(data)
                break
            arrays = []
            for _ in range(4):   # positions, velocities, accelerations, effort
                pos += (-(pos - 4)) % 4
                (m,) = _U32.unpack_from(data, pos)
                pos += 4
                if m:
                    pos += (-(pos - 4)) % 8
                    arrays.append(struct.unpack_from(f"<{m}d", data, pos))
                    pos += 8 * m
                else:
                    arrays.append(())
            pos += (-(pos - 4)) % 4
            sec, nsec = _TIME.unpack_from(data, pos)
            pos += 8
            row = rows.get(arrays[0]) if len(arrays[0]) == 4 else None
            if sec or row is None or (len(arrays[3]) != (4 if j == 0 else 0)):
                return None
            if j == 0:
                duty = arrays[3]
            starts.append(nsec)
            states.append(row)
            j += 1
    except struct.error:
        return None
    if pos != len(data) or starts[0] != 0:
        return None
    wire._check_schedule(starts, states, TOPIC_PWM)
    return wire.PwmSchedule(tick, tuple(starts), tuple(states), duty)


def sensors_from_cdr(data: bytes) -> Any:
    """``wire.decode_sensors`` of a /scara/sensors CDR payload (the reference path for any other layout)."""
    from scara_common import msgfields as wire

    tick = cdr_stamp_tick(data)
    pos = _header_end(data, tuple(wire.JOINT_NAMES))
    rec = None
    if tick is not None and pos is not None:
        fmt = _JS44 if (pos - 4) & 7 == 4 else _JS44_ALIGNED
        if len(data) - pos == fmt.size:
            np_, a0, a1, a2, a3, nv, ne, e0, e1, e2, e3 = fmt.unpack_from(data, pos)
            vals = (a0, a1, a2, a3, e0, e1, e2, e3)
            if np_ == 4 and nv == 0 and ne == 4 and all(
                    math.isfinite(x) and x == math.floor(x) and abs(x) < wire.MAX_EXACT_INT for x in vals):
                rec = wire.Sensors(tick, (int(a0), int(a1), int(a2), int(a3)), (int(e0), int(e1), int(e2), int(e3)))
    if rec is None:
        rec = wire.decode_sensors(_deserialize(data, TOPIC_SENSORS))
    return rec


def _deserialize(data: bytes, topic: str) -> Any:
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, topic_class(topic))
