"""CDR of the contract's fixed-layout messages by template: the hot path of nodes and recorders.

Every message of a control-path topic has the same layout from tick to tick; only the stamp and
the float64 values change. A :class:`Template` is built by the message layer itself
(scara_common.msgfields + scara_record.cdr, the reference serialiser) from a sample whose values
are distinct sentinels, so the byte offset of every value is found, not restated. Encoding copies
the template and packs the stamp and the values (a few microseconds instead of building nested
field dicts); decoding unpacks them and checks the message by encoding the values back: any other
layout, or a value the reference decoder would refuse (a non-integral count, a stamp off the tick
grid), is left to the reference path (rclpy deserialisation + scara_common.msgfields.decode_*),
which gives the same value or raises the same error.

/scara/pwm (1..17 points) is written and read by the compiled :func:`pwm_cdr` / :func:`parse_pwm`.
"""

from __future__ import annotations

import math
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numba
import numpy as np
from scara_common import msgfields as mf
from scara_common.records import (
    BRIDGE_ROWS,
    JOINT_NAMES,
    ROW_INDEX,
    Encoder,
    Payload,
    PwmSchedule,
    Sensors,
    Setpoint,
    SpeedCommand,
)
from scara_common.timebase import TICK_NS

from scara_record import cdr

__all__ = ["Template", "template", "encode", "decode", "ENCODABLE", "DECODABLE", "pwm_cdr", "parse_pwm", "ROW_FLOATS",
           "pwm_prefix"]

_NS_PER_S = 1_000_000_000
_STAMP = struct.Struct("<iI")
#: the bridge states of each row code as floats (what /scara/pwm carries)
ROW_FLOATS = np.array([[float(b) for b in r] for r in BRIDGE_ROWS], np.float64)


@dataclass(frozen=True)
class Template:
    """CDR of one topic's messages: ``data`` with the stamp at bytes 4..12 and ``runs`` of float64
    values (byte offset, count) in value order."""

    topic: str
    data: bytes
    runs: tuple[tuple[int, int], ...]
    structs: tuple[struct.Struct, ...]

    @property
    def n_values(self) -> int:
        return sum(n for _, n in self.runs)

    def encode(self, stamp_ns: int, values: Any) -> bytes:
        """The message of ``values`` (``n_values`` floats) stamped ``stamp_ns``."""
        b = bytearray(self.data)
        _STAMP.pack_into(b, 4, stamp_ns // _NS_PER_S, stamp_ns % _NS_PER_S)
        if self._one is not None:
            self._one.pack_into(b, self.runs[0][0], *values)
            return bytes(b)
        i = 0
        for (off, n), st in zip(self.runs, self.structs, strict=True):
            st.pack_into(b, off, *values[i:i + n])
            i += n
        return bytes(b)

    @property
    def _one(self) -> struct.Struct | None:
        """The struct of the values when they form one run (the common case), else None."""
        return self.structs[0] if len(self.structs) == 1 else None

    def values(self, data: bytes) -> tuple[int, list[float]] | None:
        """(stamp ns, values) of a message of this layout; None if it is not exactly this layout."""
        if len(data) != len(self.data):
            return None
        sec, nsec = _STAMP.unpack_from(data, 4)
        vals: list[float] = []
        for (off, _), st in zip(self.runs, self.structs, strict=True):
            vals.extend(st.unpack_from(data, off))
        stamp = sec * _NS_PER_S + nsec
        if nsec >= _NS_PER_S or stamp < 0 or self.encode(stamp, vals) != data:
            return None
        return stamp, vals


def _runs(data: bytes, sentinels: list[float]) -> tuple[tuple[int, int], ...]:
    offs = []
    for v in sentinels:
        pat = struct.pack("<d", v)
        i = data.find(pat)
        if i < 0 or data.find(pat, i + 1) >= 0:
            raise RuntimeError(f"template: sentinel {v!r} not found exactly once")
        offs.append(i)
    runs: list[list[int]] = []
    for o in offs:
        if runs and runs[-1][0] + 8 * runs[-1][1] == o:
            runs[-1][1] += 1
        else:
            runs.append([o, 1])
    return tuple((o, n) for o, n in runs)


def _sample(topic: str, s: list[float]) -> mf.WireMsg:
    """A message of ``topic`` with the sentinel values ``s`` in every value slot (value order)."""
    si = [int(v) for v in s]
    js = mf._joint_state
    samples: dict[str, Callable[[], mf.WireMsg]] = {
        mf.TOPIC_SENSORS: lambda: mf.encode_sensors(Sensors(1, tuple(si[:4]), tuple(si[4:8]))),  # type: ignore[arg-type]
        mf.TOPIC_ENCODER: lambda: mf.encode_encoder(Encoder(1, tuple(si[:4]))),  # type: ignore[arg-type]
        mf.TOPIC_SPEED_COMMAND: lambda: js(mf.TOPIC_SPEED_COMMAND, 1, JOINT_NAMES, s[:4], s[4:8], s[8:12]),
        mf.TOPIC_CURRENT_COMMAND: lambda: mf.encode_current_command(1, s[:4], s[4:8]),
        mf.TOPIC_JOINT_STATES: lambda: mf.encode_joint_states(1, s[:4], s[4:8], s[8:12]),
        mf.TOPIC_MOTOR_STATES: lambda: mf.encode_motor_states(1, s[:4], s[4:8], s[8:12]),
        mf.TOPIC_SETPOINT: lambda: mf.encode_setpoint(Setpoint(1, tuple(si[:4]), 0.0, (0.0,) * 4, (0.0,) * 4)),  # type: ignore[arg-type]
        mf.TOPIC_PAYLOAD: lambda: mf.encode_payload(Payload(1, s[0])),
        mf.TOPIC_DESIRED: lambda: mf.encode_desired(Setpoint(1, (0,) * 4, 0.0, tuple(s[:4]), tuple(s[4:8]))),  # type: ignore[arg-type]
        mf.TOPIC_CLOCK: lambda: mf.encode_clock(1),
    }
    return samples[topic]()


#: values per message of each fixed-layout topic
_N = {mf.TOPIC_SENSORS: 8, mf.TOPIC_ENCODER: 4, mf.TOPIC_SPEED_COMMAND: 12, mf.TOPIC_CURRENT_COMMAND: 8,
      mf.TOPIC_JOINT_STATES: 12, mf.TOPIC_MOTOR_STATES: 12, mf.TOPIC_SETPOINT: 4, mf.TOPIC_PAYLOAD: 1,
      mf.TOPIC_DESIRED: 8, mf.TOPIC_CLOCK: 0}


@cache
def template(topic: str) -> Template:
    """The template of a fixed-layout topic (built once per process)."""
    s = [float(1_000_003 + 7 * i) for i in range(_N[topic])]
    data = cdr.wire_to_cdr(_sample(topic, s))
    if data[4:12] != _STAMP.pack(0, TICK_NS):
        raise RuntimeError(f"{topic} template: the stamp is not at bytes 4..12")
    runs = _runs(data, s)
    return Template(topic, data, runs, tuple(struct.Struct(f"<{n}d") for _, n in runs))


# --------------------------------------------------------------------------- values <-> floats

def _f(v: Any) -> list[float]:
    return v.tolist() if hasattr(v, "tolist") else [float(x) for x in v]


_ON, _OFF = (1.0,) * 4, (0.0,) * 4

#: output value of a topic (as the blocks publish it) -> the template's values (ints pack as doubles exactly:
#: every count is below 2^53, checked where the kernels make them)
_TO_FLOATS: dict[str, Callable[[Any], Any]] = {
    mf.TOPIC_SENSORS: lambda v: v.counts + v.current_adc,
    mf.TOPIC_ENCODER: lambda v: v.counts,
    mf.TOPIC_SPEED_COMMAND: lambda v: v.da_code + tuple(v.volts) + (_ON if v.enabled else _OFF),
    mf.TOPIC_CURRENT_COMMAND: lambda v: _f(v[1]) + _f(v[2]),
    mf.TOPIC_JOINT_STATES: lambda v: _f(v.q) + _f(v.qd) + _f(v.tau_link),
    mf.TOPIC_MOTOR_STATES: lambda v: _f(v.theta_m) + _f(v.omega_m) + _f(v.tau_m),
    mf.TOPIC_SETPOINT: lambda v: v.counts,
    mf.TOPIC_PAYLOAD: lambda v: (float(v.kg),),
    mf.TOPIC_DESIRED: lambda v: tuple(v.q_des) + tuple(v.qd_des),
    mf.TOPIC_CLOCK: lambda v: (),
}
ENCODABLE = frozenset(_TO_FLOATS) | {mf.TOPIC_PWM}


def _ints(vals: list[float]) -> tuple[int, ...] | None:
    if all(math.isfinite(x) and x == math.floor(x) and abs(x) < mf.MAX_EXACT_INT for x in vals):
        return tuple(int(x) for x in vals)
    return None


def _speed(t: int, v: list[float]) -> SpeedCommand | None:
    codes = _ints(v[:4])
    if codes is None or any(e not in (0.0, 1.0) for e in v[8:]):
        return None
    return SpeedCommand(t, codes, tuple(v[4:8]), all(e == 1.0 for e in v[8:]))  # type: ignore[arg-type]


def _payload(t: int, v: list[float]) -> Payload | None:
    return Payload(t, v[0]) if math.isfinite(v[0]) and v[0] >= 0.0 else None


def _counts_of(make: Callable[[int, tuple[int, ...]], Any], n: int) -> Callable[[int, list[float]], Any]:
    def build(t: int, v: list[float]) -> Any:
        c = _ints(v[:n])
        return None if c is None else make(t, c)

    return build


_FROM_FLOATS: dict[str, Callable[[int, list[float]], Any]] = {
    mf.TOPIC_SENSORS: lambda t, v: (lambda c: None if c is None else Sensors(t, c[:4], c[4:]))(_ints(v)),  # type: ignore[misc]
    mf.TOPIC_ENCODER: _counts_of(Encoder, 4),
    mf.TOPIC_SPEED_COMMAND: _speed,
    mf.TOPIC_SETPOINT: _counts_of(lambda t, c: Setpoint(t, c, math.nan, (math.nan,) * 4, (math.nan,) * 4), 4),  # type: ignore[arg-type]
    mf.TOPIC_PAYLOAD: _payload,
}
DECODABLE = frozenset(_FROM_FLOATS) | {mf.TOPIC_PWM}


def encode(topic: str, stamp_tick: int, value: Any) -> bytes:
    """The CDR of a block's output ``value`` on a fixed-layout topic at tick ``stamp_tick``
    (byte-equal to scara_record.cdr.wire_to_cdr(scara_common.msgfields.encode(...)))."""
    if topic == mf.TOPIC_PWM:
        return pwm_bytes(value)
    return template(topic).encode(stamp_tick * TICK_NS, _TO_FLOATS[topic](value))


def decode(topic: str, data: bytes) -> Any | None:
    """The input value of a message of a fixed-layout topic; None: not the template's layout or a
    value the reference decoder would refuse (take the reference path then)."""
    if topic == mf.TOPIC_PWM:
        return pwm_from_bytes(data)
    got = template(topic).values(data)
    if got is None:
        return None
    stamp, vals = got
    if stamp % TICK_NS:
        return None
    return _FROM_FLOATS[topic](stamp // TICK_NS, vals)


# --------------------------------------------------------------------------- /scara/pwm (compiled)


@cache
def pwm_prefix() -> np.ndarray:
    """CDR of /scara/pwm up to (not including) its points count, stamp zeroed, as uint8."""
    pwm = mf.encode_pwm(PwmSchedule(1, (0,), ((0, 0, 0, 0),), (0.0,) * 4))  # type: ignore[arg-type]
    b = cdr.fields_to_cdr(mf.JOINT_TRAJECTORY, dict(pwm.fields, points=[]))[:-4]
    return np.frombuffer(b, np.uint8).copy()


@numba.njit(cache=True)
def _u(buf, pos, v, nbytes):  # pragma: no cover - compiled
    """Little-endian unsigned integer of ``nbytes`` at ``pos``."""
    for b in range(nbytes):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


@numba.njit(cache=True)
def _rd(buf, pos, nbytes):  # pragma: no cover - compiled
    v = 0
    for b in range(nbytes):
        v |= np.int64(buf[pos + b]) << (8 * b)
    return v


@numba.njit(cache=True)
def _f64(buf, q, v, fbuf, fbytes):  # pragma: no cover - compiled
    fbuf[0] = v
    for b in range(8):
        buf[q + b] = fbytes[b]
    return q + 8


@numba.njit(cache=True)
def pwm_cdr(buf, d, ts, prefix, nf, starts, codes, duty, rowf, fbuf, fbytes):  # pragma: no cover - compiled
    """/scara/pwm (trajectory_msgs/JointTrajectory) as scara_record.cdr writes it, into ``buf`` from
    offset ``d`` (the encapsulation header); returns the end offset. Points: 4 positions (the bridge
    states of row ``codes[j]``), no velocities/accelerations, effort = duty on point 0 only,
    time_from_start = starts[j] ns. ``rowf``: :data:`ROW_FLOATS` (each row's 4 doubles are copied
    as its 32 bytes)."""
    rowb = rowf.view(np.uint8)
    n = prefix.shape[0]
    buf[d:d + n] = prefix
    _u(buf, d + 4, ts // 1_000_000_000, 4)
    _u(buf, d + 8, ts % 1_000_000_000, 4)
    q = d + n
    _u(buf, q, nf, 4)
    q += 4
    for j in range(nf):
        # positions: 4-aligned count, then the doubles 8-aligned (relative to the byte after the header)
        _u(buf, q, 4, 4)
        q += 4
        if (q - d - 4) & 7:
            _u(buf, q, 0, 4)
            q += 4
        c = codes[j]
        for b in range(32):
            buf[q + b] = rowb[c, b]
        q += 32
        _u(buf, q, 0, 4)       # velocities []
        _u(buf, q + 4, 0, 4)   # accelerations []
        q += 8
        if j == 0:             # effort = duty
            _u(buf, q, 4, 4)
            q += 4
            if (q - d - 4) & 7:
                _u(buf, q, 0, 4)
                q += 4
            for i in range(4):
                q = _f64(buf, q, duty[i], fbuf, fbytes)
        else:
            _u(buf, q, 0, 4)
            q += 4
        _u(buf, q, 0, 4)             # time_from_start.sec
        _u(buf, q + 4, starts[j], 4)  # time_from_start.nanosec
        q += 8
    return q


@numba.njit(cache=True)
def parse_pwm(data, prefix, tick_ns, starts, codes, duty):  # pragma: no cover - compiled
    """/scara/pwm CDR (uint8) written exactly as :func:`pwm_cdr` writes it -> (stamp ns, n intervals)
    into ``starts``/``codes``/``duty``; n < 0 when it is not that layout or not a valid schedule
    (starts from 0, increasing, below the period; states -1, 0, +1; 1..17 points)."""
    n = prefix.shape[0]
    size = data.shape[0]
    if size < n + 4:
        return 0, -1
    for b in range(n):
        if (b < 4 or b >= 12) and data[b] != prefix[b]:
            return 0, -2
    sec = _rd(data, 4, 4)
    nsec = _rd(data, 8, 4)
    if sec >= 2 ** 31 or nsec >= 1_000_000_000:
        return 0, -3
    stamp = sec * 1_000_000_000 + nsec
    q = n
    nf = _rd(data, q, 4)
    q += 4
    if nf < 1 or nf > starts.shape[0]:
        return stamp, -4
    fb = np.empty(1)
    fv = fb.view(np.uint8)
    prev = -1
    for j in range(nf):
        if q + 8 > size or _rd(data, q, 4) != 4:
            return stamp, -5
        q += 4
        if (q - 4) & 7:
            if _rd(data, q, 4) != 0:
                return stamp, -6
            q += 4
        if q + 32 + 12 > size:
            return stamp, -7
        code = 0
        for _ in range(4):
            for b in range(8):
                fv[b] = data[q + b]
            q += 8
            x = fb[0]
            if x == 1.0:
                s = 2
            elif x == 0.0:
                s = 1
            elif x == -1.0:
                s = 0
            else:
                return stamp, -8
            code = code * 3 + s
        if _rd(data, q, 4) != 0 or _rd(data, q + 4, 4) != 0:   # velocities, accelerations []
            return stamp, -9
        q += 8
        ne = _rd(data, q, 4)
        q += 4
        if j == 0:
            if ne != 4:
                return stamp, -10
            if (q - 4) & 7:
                if _rd(data, q, 4) != 0:
                    return stamp, -11
                q += 4
            if q + 32 > size:
                return stamp, -12
            for i in range(4):
                for b in range(8):
                    fv[b] = data[q + b]
                q += 8
                duty[i] = fb[0]
        elif ne != 0:
            return stamp, -13
        if q + 8 > size or _rd(data, q, 4) != 0:
            return stamp, -14
        t = _rd(data, q + 4, 4)
        q += 8
        if (j == 0 and t != 0) or t <= prev or t >= tick_ns:
            return stamp, -15
        prev = t
        starts[j] = t
        codes[j] = code
    if q != size:
        return stamp, -16
    return stamp, nf


class _PwmScratch:
    def __init__(self) -> None:
        self.prefix = pwm_prefix()
        self.buf = np.zeros(2048, np.uint8)
        self.fbuf = np.empty(1)
        self.fbytes = self.fbuf.view(np.uint8)
        self.starts = np.zeros(17, np.int64)
        self.codes = np.zeros(17, np.int64)
        self.duty = np.zeros(4)


_LOCAL = threading.local()


def _scratch() -> _PwmScratch:
    """This thread's buffers: a sweep on a dask cluster runs several engines in one process's threads."""
    w = getattr(_LOCAL, "pw", None)
    if w is None:
        w = _LOCAL.pw = _PwmScratch()
    return w


def pwm_bytes(s: PwmSchedule) -> bytes:
    """CDR of a /scara/pwm schedule (its row codes, computed if the producer did not carry them)."""
    codes = s.codes if s.codes is not None else tuple(ROW_INDEX[tuple(r)] for r in s.states)
    n = len(s.starts_ns)
    w = _scratch()
    w.starts[:n] = s.starts_ns
    w.codes[:n] = codes
    w.duty[:] = s.duty
    end = pwm_cdr(w.buf, 0, s.tick * TICK_NS, w.prefix, n, w.starts, w.codes, w.duty, ROW_FLOATS, w.fbuf, w.fbytes)
    return w.buf[:end].tobytes()


def pwm_from_bytes(data: bytes) -> PwmSchedule | None:
    """The PwmSchedule (with its row codes) of a /scara/pwm CDR of the canonical layout, else None."""
    w = _scratch()
    stamp, nf = parse_pwm(np.frombuffer(data, np.uint8), w.prefix, TICK_NS, w.starts, w.codes, w.duty)
    if nf < 0 or stamp % TICK_NS:
        return None
    codes = tuple(w.codes[:nf].tolist())
    rows = BRIDGE_ROWS
    return PwmSchedule(stamp // TICK_NS, tuple(w.starts[:nf].tolist()), tuple([rows[c] for c in codes]),  # type: ignore[arg-type]
                       tuple(w.duty.tolist()), codes)  # type: ignore[arg-type]
