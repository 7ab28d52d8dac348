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
import struct
from functools import cache
from typing import Any

from rclpy.serialization import deserialize_message
from scara_common.msgfields import DECODERS, TOPIC_TYPES, WireMsg
from scara_common.records import TOPIC_PWM, TOPIC_SENSORS
from scara_common.timebase import TICK_NS
from scara_record import fastcdr
from scara_record.cdr import fields_to_cdr

__all__ = ["msg_class", "to_msg", "fill", "topic_class", "stamp_tick", "to_cdr", "cdr_stamp_tick", "from_cdr",
           "pwm_from_cdr", "sensors_from_cdr"]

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


# --------------------------------------------------------------------------- CDR
# The control-path messages travel as CDR bytes: the publisher writes them with the template codec
# (scara_record.fastcdr, the reference serialiser's bytes) and the readers parse them with it; any
# other layout (or a value it refuses) takes the reference path (rclpy deserialisation +
# scara_common.msgfields.decode_*), which gives the same value or raises the same error.

_TIME = struct.Struct("<iI")
_NS_PER_S = 1_000_000_000


def to_cdr(w: WireMsg) -> bytes:
    """CDR bytes (with encapsulation header) of a wire message: the engine's serialisation."""
    return fields_to_cdr(w.msgtype, w.fields)


def cdr_stamp_tick(data: bytes) -> int | None:
    """Tick of the ``header.stamp`` at the start of a little-endian CDR message; None if off the grid."""
    sec, nsec = _TIME.unpack_from(data, 4)
    ns = sec * _NS_PER_S + nsec
    if data[1] != 1 or ns < 0 or ns % TICK_NS or nsec >= _NS_PER_S:
        return None
    return ns // TICK_NS


def from_cdr(topic: str, data: bytes) -> Any:
    """The input value of a CDR message of ``topic`` (template codec, else the reference path)."""
    v = fastcdr.decode(topic, data) if topic in fastcdr.DECODABLE else None
    return v if v is not None else DECODERS[topic](_deserialize(data, topic))


def pwm_from_cdr(data: bytes) -> Any:
    """``msgfields.decode_pwm`` of a /scara/pwm CDR payload."""
    return from_cdr(TOPIC_PWM, data)


def sensors_from_cdr(data: bytes) -> Any:
    """``msgfields.decode_sensors`` of a /scara/sensors CDR payload."""
    return from_cdr(TOPIC_SENSORS, data)


def _deserialize(data: bytes, topic: str) -> Any:
    return deserialize_message(data, topic_class(topic))
