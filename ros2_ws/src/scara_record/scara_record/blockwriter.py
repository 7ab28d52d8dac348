"""MCAP message records of many fixed-layout messages at once (the compiled engine's recorder).

The in-process engines publish the same messages; the compiled one holds a block of ticks as
arrays and writes their records in one compiled pass: each fixed-layout topic is a CDR template
built by the message layer itself (scara_common.msgfields + scara_record.cdr) in which sentinel
values mark the float64 slots (:func:`templates`), /scara/pwm (a variable number of points) is
written out as scara_record.cdr writes it, and other messages (diagnostics) come pre-serialised.
:func:`serialize_block` writes them in the publication order of a tick (docs/architecture.md).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numba
import numpy as np
from scara_common import msgfields as mf
from scara_common.records import JOINT_NAMES, PwmSchedule, Sensors, Setpoint
from scara_common.timebase import TICK_NS

from scara_record import cdr

__all__ = ["Templates", "templates", "serialize_block", "T", "N_TEMPLATES", "REC_HEADER", "ROW_FLOATS"]

#: template index of each fixed-layout topic (and the /scara/pwm prefix)
T = {mf.TOPIC_SENSORS: 0, mf.TOPIC_JOINT_STATES: 1, mf.TOPIC_MOTOR_STATES: 2, mf.TOPIC_CLOCK: 3,
     mf.TOPIC_SETPOINT: 4, mf.TOPIC_PAYLOAD: 5, mf.TOPIC_DESIRED: 6, mf.TOPIC_SPEED_COMMAND: 7,
     mf.TOPIC_CURRENT_COMMAND: 8, mf.TOPIC_PWM: 9}
N_TEMPLATES = len(T)
_SENS, _JS, _MS, _CLOCK, _SETP, _PAY, _DES, _SPD, _CC, _PWM = range(N_TEMPLATES)
REC_HEADER = 31   # MCAP message record: op (1), length (8), channel (2), sequence (4), log time (8), publish time (8)
#: the bridge states of each row code as floats (what /scara/pwm carries)
ROW_FLOATS = np.array([[float(b) for b in r] for r in mf.BRIDGE_ROWS], np.float64)


@dataclass(frozen=True)
class Templates:
    """CDR templates of the fixed-layout topics (:data:`T`) and the /scara/pwm prefix."""

    data: np.ndarray     # uint8, all templates back to back
    offset: np.ndarray   # int64 (N_TEMPLATES,)
    length: np.ndarray   # int64 (N_TEMPLATES,)
    slots: np.ndarray    # int64 (N_TEMPLATES, 12): byte offset of each float64 value in the CDR, -1 = none


def _slots(data: bytes, values: list[float]) -> list[int]:
    out = []
    for v in values:
        pat = struct.pack("<d", v)
        i = data.find(pat)
        if i < 0 or data.find(pat, i + 1) >= 0:
            raise RuntimeError(f"template: sentinel {v!r} not found exactly once")
        out.append(i)
    return out


def templates() -> Templates:
    """Templates built by the message encoders themselves (sentinel values located in the bytes), so
    they follow any change of the layouts."""
    to = cdr.wire_to_cdr
    s = [float(1_000_003 + 7 * i) for i in range(12)]
    si = [int(v) for v in s]
    sp = Setpoint(1, tuple(si[:4]), s[4], tuple(s[4:8]), tuple(s[8:12]))  # type: ignore[arg-type]
    spd = mf._joint_state(mf.TOPIC_SPEED_COMMAND, 1, JOINT_NAMES, s[:4], s[4:8], s[8:12])   # enable slots too
    msgs: list[tuple[bytes, list[float]]] = [
        (to(mf.encode_sensors(Sensors(1, tuple(si[:4]), tuple(si[4:8])))), s[:8]),  # type: ignore[arg-type]
        (to(mf.encode_joint_states(1, s[:4], s[4:8], s[8:12])), s),
        (to(mf.encode_motor_states(1, s[:4], s[4:8], s[8:12])), s),
        (to(mf.encode_clock(1)), []),
        (to(mf.encode_setpoint(sp)), s[:4]),
        (to(mf.encode_payload(mf.Payload(1, s[4]))), s[4:5]),
        (to(mf.encode_desired(sp)), s[4:12]),
        (to(spd), s),
        (to(mf.encode_current_command(1, s[:4], s[4:8])), s[:8]),
    ]
    pwm = mf.encode_pwm(PwmSchedule(1, (0,), (mf.canonical_row((0, 0, 0, 0)),), (0.0,) * 4))  # type: ignore[arg-type]
    prefix = cdr.fields_to_cdr(mf.JOINT_TRAJECTORY, dict(pwm.fields, points=[]))[:-4]   # up to the points count
    msgs.append((prefix, []))
    data, offs, lens = [], [], []
    slots = np.full((N_TEMPLATES, 12), -1, np.int64)
    pos = 0
    for t, (b, vals) in enumerate(msgs):
        if b[4:12] != struct.pack("<iI", 0, TICK_NS) and t != _PWM:
            raise RuntimeError(f"template {t}: stamp not at bytes 4..12")
        for j, off in enumerate(_slots(b, vals)):
            slots[t, j] = off
        data.append(b)
        offs.append(pos)
        lens.append(len(b))
        pos += len(b)
    return Templates(np.frombuffer(b"".join(data), np.uint8).copy(), np.array(offs, np.int64),
                     np.array(lens, np.int64), slots)


@numba.njit(cache=True)
def _u(buf, pos, v, nbytes):  # pragma: no cover - compiled
    """Little-endian unsigned integer of ``nbytes`` at ``pos``."""
    for b in range(nbytes):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


@numba.njit(cache=True)
def _rec_head(buf, pos, cid, ts, dlen):  # pragma: no cover - compiled
    buf[pos] = 0x05
    _u(buf, pos + 1, 22 + dlen, 8)
    _u(buf, pos + 9, cid, 2)
    _u(buf, pos + 11, 0, 4)
    _u(buf, pos + 15, ts, 8)
    _u(buf, pos + 23, ts, 8)


@numba.njit(cache=True)
def _stamp(buf, dpos, ts):  # pragma: no cover - compiled
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) right after the encapsulation header."""
    _u(buf, dpos + 4, ts // 1_000_000_000, 4)
    _u(buf, dpos + 8, ts % 1_000_000_000, 4)


@numba.njit(cache=True)
def _f64(buf, q, v, fbuf, fbytes):  # pragma: no cover - compiled
    fbuf[0] = v
    for b in range(8):
        buf[q + b] = fbytes[b]
    return q + 8


@numba.njit(cache=True, inline="always")
def _f64x4(buf, q, d, v, fbuf, fbytes):  # pragma: no cover - compiled
    """float64[] of the 4 values ``v`` at ``q``: the 4-aligned count, then the doubles 8-aligned
    (relative to the byte after the encapsulation header at ``d``); returns the end."""
    _u(buf, q, 4, 4)
    q += 4
    if (q - d - 4) & 7:
        _u(buf, q, 0, 4)
        q += 4
    for i in range(4):
        q = _f64(buf, q, v[i], fbuf, fbytes)
    return q


@numba.njit(cache=True)
def _fixed(buf, pos, t, cid, ts, tm, vals, row, fbuf, fbytes):  # pragma: no cover - compiled
    """One fixed-layout message (template ``t`` with its float64 slots from ``vals[row]``); returns the end."""
    data, offset, length, slots = tm
    n = length[t]
    _rec_head(buf, pos, cid, ts, n)
    d = pos + REC_HEADER
    o = offset[t]
    buf[d:d + n] = data[o:o + n]
    _stamp(buf, d, ts)
    for s in range(slots.shape[1]):
        off = slots[t, s]
        if off < 0:
            break
        _f64(buf, d + off, vals[row, s], fbuf, fbytes)
    return d + n


@numba.njit(cache=True)
def _pwm_msg(buf, pos, cid, ts, tm, nf, starts, codes, duty, rowf, fbuf, fbytes):  # pragma: no cover - compiled
    """/scara/pwm (trajectory_msgs/JointTrajectory) as scara_record.cdr writes it; returns the end."""
    data, offset, length, _ = tm
    d = pos + REC_HEADER
    o = offset[_PWM]
    n = length[_PWM]
    buf[d:d + n] = data[o:o + n]
    _stamp(buf, d, ts)
    q = d + n
    _u(buf, q, nf, 4)
    q += 4
    for j in range(nf):
        q = _f64x4(buf, q, d, rowf[codes[j]], fbuf, fbytes)   # positions = the bridge states
        _u(buf, q, 0, 4)       # velocities []
        _u(buf, q + 4, 0, 4)   # accelerations []
        q += 8
        if j == 0:             # effort = duty
            q = _f64x4(buf, q, d, duty, fbuf, fbytes)
        else:
            _u(buf, q, 0, 4)
            q += 4
        _u(buf, q, 0, 4)             # time_from_start.sec
        _u(buf, q + 4, starts[j], 4)  # time_from_start.nanosec
        q += 8
    _rec_head(buf, pos, cid, ts, q - d)
    return q


@numba.njit(cache=True)
def _add(rec_off, rec_cid, rec_ts, nm, pos, cid, ts):  # pragma: no cover - compiled
    rec_off[nm] = pos
    rec_cid[nm] = cid
    rec_ts[nm] = ts
    return nm + 1


@numba.njit(cache=True)
def serialize_block(k0, k1, periods, cids, tm, v_sens, v_js, v_ms, v_setp, v_pay, v_des, v_spd, v_cc, nfti, starts,
                    codes, duty, rowf, blob, blob_off, blob_len, blob_tick, blob_slot, blob_cid, buf, rec_off, rec_cid,
                    rec_ts):  # pragma: no cover - compiled
    """MCAP message records of ticks k0..k1-1 into ``buf`` in a tick's publication order.

    Per tick: /scara/sensors; every ``periods[_JS]`` ticks joint states, motor states, /clock; every
    ``periods[_SETP]`` setpoint, payload, desired; then blobs of slot 0 (main's /diagnostics);
    speed command (every ``periods[_SPD]``), blobs of slot 1; current command (every
    ``periods[_CC]``), /scara/pwm, blobs of slots 2 and 3. ``cids``: MCAP channel id per template
    topic; values block-relative (row = (k - k0) // period); ``blob*``: pre-serialised CDR messages
    with their tick, slot and channel, sorted by (tick, slot). Returns (bytes, messages) written;
    ``rec_off``/``rec_cid``/``rec_ts`` get each record's offset, channel id and log time.
    """
    fbuf = np.empty(1)
    fbytes = fbuf.view(np.uint8)
    pos = 0
    nm = 0
    bi = 0
    nb = blob_tick.shape[0]
    for k in range(k0, k1):
        ts = k * TICK_NS
        r = k - k0
        nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[_SENS], ts)
        pos = _fixed(buf, pos, _SENS, cids[_SENS], ts, tm, v_sens, r, fbuf, fbytes)
        if k % periods[_JS] == 0:
            for t in (_JS, _MS, _CLOCK):
                nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[t], ts)
                pos = _fixed(buf, pos, t, cids[t], ts, tm, v_js if t == _JS else v_ms, r // periods[t], fbuf, fbytes)
        if k % periods[_SETP] == 0:
            for t in (_SETP, _PAY, _DES):
                vv = v_setp if t == _SETP else v_pay if t == _PAY else v_des
                nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[t], ts)
                pos = _fixed(buf, pos, t, cids[t], ts, tm, vv, r // periods[t], fbuf, fbytes)
        for slot in range(4):
            if slot == 1 and k % periods[_SPD] == 0:
                nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[_SPD], ts)
                pos = _fixed(buf, pos, _SPD, cids[_SPD], ts, tm, v_spd, r // periods[_SPD], fbuf, fbytes)
            if slot == 2:
                if k % periods[_CC] == 0:
                    nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[_CC], ts)
                    pos = _fixed(buf, pos, _CC, cids[_CC], ts, tm, v_cc, r // periods[_CC], fbuf, fbytes)
                nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[_PWM], ts)
                pos = _pwm_msg(buf, pos, cids[_PWM], ts, tm, nfti[r], starts[r], codes[r], duty[r], rowf, fbuf,
                               fbytes)
            while bi < nb and blob_tick[bi] == k and blob_slot[bi] == slot:
                n = blob_len[bi]
                nm = _add(rec_off, rec_cid, rec_ts, nm, pos, blob_cid[bi], ts)
                _rec_head(buf, pos, blob_cid[bi], ts, n)
                d = pos + REC_HEADER
                o = blob_off[bi]
                buf[d:d + n] = blob[o:o + n]
                pos = d + n
                bi += 1
    return pos, nm
