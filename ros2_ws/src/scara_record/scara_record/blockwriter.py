"""MCAP message records of many fixed-layout messages at once (the compiled engine's recorder).

The in-process engines publish the same messages; the compiled one holds a block of ticks as
arrays and writes their records in one compiled pass: each fixed-layout topic is its
scara_record.fastcdr template (:func:`templates`), /scara/pwm (a variable number of points) is
written by fastcdr.pwm_cdr, and other messages (diagnostics) come pre-serialised.
:func:`serialize_block` writes them in the publication order of a tick (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scara_common import msgfields as mf
from scara_common.timebase import TICK_NS

from scara_record import fastcdr
from scara_record.fastcdr import ROW_FLOATS, pwm_cdr

__all__ = ["Templates", "templates", "serialize_block", "T", "N_TEMPLATES", "REC_HEADER", "ROW_FLOATS"]

#: template index of each fixed-layout topic (and the /scara/pwm prefix)
T = {mf.TOPIC_SENSORS: 0, mf.TOPIC_JOINT_STATES: 1, mf.TOPIC_MOTOR_STATES: 2, mf.TOPIC_CLOCK: 3,
     mf.TOPIC_SETPOINT: 4, mf.TOPIC_PAYLOAD: 5, mf.TOPIC_DESIRED: 6, mf.TOPIC_SPEED_COMMAND: 7,
     mf.TOPIC_CURRENT_COMMAND: 8, mf.TOPIC_PWM: 9, mf.TOPIC_ENCODER: 10}
N_TEMPLATES = len(T)
_SENS, _JS, _MS, _CLOCK, _SETP, _PAY, _DES, _SPD, _CC, _PWM, _ENC = range(N_TEMPLATES)
REC_HEADER = 31   # MCAP message record: op (1), length (8), channel (2), sequence (4), log time (8), publish time (8)


@dataclass(frozen=True)
class Templates:
    """CDR templates of the fixed-layout topics (:data:`T`, scara_record.fastcdr) and the /scara/pwm prefix."""

    data: np.ndarray     # uint8, all templates back to back
    offset: np.ndarray   # int64 (N_TEMPLATES,)
    length: np.ndarray   # int64 (N_TEMPLATES,)
    slots: np.ndarray    # int64 (N_TEMPLATES, 12): byte offset of each float64 value in the CDR, -1 = none


def templates() -> Templates:
    """The fastcdr templates of every fixed-layout topic, packed for the compiled writer."""
    data, offs, lens = [], [], []
    slots = np.full((N_TEMPLATES, 12), -1, np.int64)
    pos = 0
    for topic, t in sorted(T.items(), key=lambda x: x[1]):
        if topic == mf.TOPIC_PWM:
            b = fastcdr.pwm_prefix().tobytes()
        else:
            tm = fastcdr.template(topic)
            b = tm.data
            j = 0
            for off, n in tm.runs:
                for i in range(n):
                    slots[t, j] = off + 8 * i
                    j += 1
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
        fbuf[0] = vals[row, s]
        for b in range(8):
            buf[d + off + b] = fbytes[b]
    return d + n


@numba.njit(cache=True)
def _pwm_msg(buf, pos, cid, ts, tm, nf, starts, codes, duty, rowf, fbuf, fbytes):  # pragma: no cover - compiled
    """/scara/pwm as one MCAP message record (scara_record.fastcdr.pwm_cdr after the header)."""
    data, offset, length, _ = tm
    d = pos + REC_HEADER
    q = pwm_cdr(buf, d, ts, data[offset[_PWM]:offset[_PWM] + length[_PWM]], nf, starts, codes, duty, rowf, fbuf,
                fbytes)
    _rec_head(buf, pos, cid, ts, q - d)
    return q


@numba.njit(cache=True)
def _add(rec_off, rec_cid, rec_ts, nm, pos, cid, ts):  # pragma: no cover - compiled
    rec_off[nm] = pos
    rec_cid[nm] = cid
    rec_ts[nm] = ts
    return nm + 1


@numba.njit(cache=True)
def serialize_block(k0, k1, periods, cids, tm, v_sens, v_enc, v_js, v_ms, v_setp, v_pay, v_des, v_spd, v_cc, nfti,
                    starts, codes, duty, rowf, blob, blob_off, blob_len, blob_tick, blob_slot, blob_cid, buf, rec_off,
                    rec_cid, rec_ts):  # pragma: no cover - compiled
    """MCAP message records of ticks k0..k1-1 into ``buf`` in a tick's publication order.

    Per tick: /scara/sensors; every ``periods[_ENC]`` ticks /scara/encoder; every ``periods[_JS]``
    ticks joint states, motor states, /clock; every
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
        if k % periods[_ENC] == 0:
            nm = _add(rec_off, rec_cid, rec_ts, nm, pos, cids[_ENC], ts)
            pos = _fixed(buf, pos, _ENC, cids[_ENC], ts, tm, v_enc, r // periods[_ENC], fbuf, fbytes)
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
