"""The compiled runner: the blocks' own kernels called in the schedule's order, as far as the inputs allow.

:func:`run` does, tick by tick and phase by phase, what :class:`scara_common.composition.Runner`
does with the Python faces of the blocks, in the same update order (scara_common.graph.ORDER,
checked by :func:`check_order`): plant outputs (``scara_plant.kernel.sense``, ``joint_sample``), main
(``scara_main.kernel.step`` on the encoder counts of k - 80), axis (``scara_axis.kernel.step``),
servo (``scara_servo.kernel.step``), plant update (payload, ``scara_plant.kernel.advance``).
No law is written here: the loop moves values between the kernels and writes every message
as an MCAP message record (scara_record.blockwriter) in publication order.

Any set of the blocks may be local (``loc``); the inputs the local blocks need from the others
come from ring buffers (:class:`Rings`) filled as messages arrive; when one is missing the run
stops at that phase and returns WAIT, and the next call resumes there (lockstep, never earlier).
A phase checks all its inputs before it does anything, so a resumed phase runs exactly once.
Where a block's /diagnostics are due (its grid, or the step on which its fault mark changed) the
loop copies its state record and writes a placeholder record (channel ``DIAG_CID + block``),
filled with the status by the caller (scara_engine.compiled for the bag, the ROS hosts for DDS).

Used by the compiled engine (every block local, no ring) and by the ROS hosts of any composition.
"""

from __future__ import annotations

import numba
import numpy as np
from scara_axis import kernel as axis_k
from scara_common.graph import BLOCKS, DELAYABLE, MAX_LINK_DELAY, ORDER
from scara_common.records import ROW_INDEX, TOPIC_ENCODER
from scara_main import kernel as main_k
from scara_plant import kernel as plant_k
from scara_record.blockwriter import (
    _CC,
    _CLOCK,
    _DES,
    _ENC,
    _JS,
    _MS,
    _PAY,
    _SENS,
    _SETP,
    _SPD,
    REC_HEADER,
    _fixed,
    _pwm_msg,
    _rec_head,
)
from scara_servo import kernel as servo_k

__all__ = ["run", "check_order", "Rings", "Records", "Snapshots", "PLANT", "MAIN", "AXIS", "SERVO", "DIAG_CID",
           "DONE", "WAIT", "FULL", "UNTIL", "ERRORS", "RING", "N_SLOTS", "DLY_PWM", "DLY_CMD", "delays_of",
           "Events", "RT_ON", "RT_LOG", "EV_PWM", "EV_CMD", "EV_SETP", "EV_PAY"]

#: block indices of ``loc``, ``marks`` and the diagnostics placeholders
PLANT, MAIN, AXIS, SERVO = 0, 1, 2, 3
#: channel id of a /diagnostics placeholder record: DIAG_CID + block index
DIAG_CID = 60000
#: return codes of :func:`run`
DONE, WAIT, FULL, UNTIL = 0, 1, 2, 3
ERRORS = {-1: "plant state became non-finite", -2: "a servo loop error became non-finite",
          -3: "an axis position error became non-finite"}
#: ring slots per input (a producer is never more than a few samples ahead in lockstep; a delayed
#: link reads up to scara_common.graph.MAX_LINK_DELAY ticks back)
RING = 128
#: indices of the link delays (``dly``): the plant's PWM, the servo's speed command
DLY_PWM, DLY_CMD = 0, 1
#: ``rt`` layout: [real time on (hold what is late), last stamp logged per EV_* input (4), ring slot of
#: the PWM held, log the deadline inputs' uses]
RT_ON, RT_LOG = 0, 6
#: the deadline inputs of the events log (real time)
EV_PWM, EV_CMD, EV_SETP, EV_PAY = 0, 1, 2, 3
#: row code of every bridge in freewheel (the PWM-off schedule, scara_common.faults.pwm_off_schedule)
OFF_ROW = ROW_INDEX[(0, 0, 0, 0)]
#: the records one tick can write at most (sensors, encoder, 3 joint-state topics, 3 main topics,
#: speed and current command, pwm, 4 diagnostics) and their bytes (generous; /scara/pwm <= 1.1 kB)
N_SLOTS, SLOT_BYTES = 16, 6000

#: the loop's fixed structure, checked against the schedule at import: phase kinds in order, each with its block
_ORDER = (("plant", "output"), ("main", "step"), ("axis", "step"), ("servo", "step"), ("plant", "update"))


def check_order() -> dict[str, int]:
    """The block periods of the schedule; raises if the derived update order is not the loop's."""
    got = tuple((ph.block, ph.kind) for ph in ORDER)
    if got != _ORDER:
        raise RuntimeError(f"the compiled loop runs {_ORDER}, the schedule derives {got}")
    return {ph.block: ph.schedule.period for ph in ORDER}


PERIOD = check_order()
#: periods the loop reads: main, axis, servo speed loop (its current-command output), encoder, joint states
PERIODS = np.array([PERIOD["main"], PERIOD["axis"], BLOCKS["servo"].output("/scara/current_command").period,
                    BLOCKS["plant"].output(TOPIC_ENCODER).period,
                    BLOCKS["plant"].output("/scara/joint_states").period], np.int64)
assert RING > MAX_LINK_DELAY, "the rings must hold the longest link delay"


def delays_of(schedules: dict) -> np.ndarray:
    """The ``dly`` array of :func:`run` from the blocks' schedules (the extra delays of the inputs
    scara_common.graph.DELAYABLE lists; any other delay is the declared one)."""
    out = np.zeros(2, np.int64)
    for (block, name), at in ((("plant", "pwm"), DLY_PWM), (("servo", "speed_command"), DLY_CMD)):
        s = schedules.get(block)
        if s is not None:
            out[at] = s.input(name).delay - BLOCKS[block].input(name).delay
    for block, s in schedules.items():
        for i in s.inputs:
            if i.name not in DELAYABLE.get(block, ()) and i.delay != BLOCKS[block].input(i.name).delay:
                raise ValueError(f"{block}.{i.name}: the compiled runner delays only {DELAYABLE}")
    return out


#: /diagnostics grid of each block (PLANT, MAIN, AXIS, SERVO)
DIAG_TICKS = np.array([BLOCKS[b].diagnostics_period for b in ("plant", "main", "axis", "servo")], np.int64)


class Rings:
    """Ring buffers of the inputs that come from outside the local blocks (slot = sample index % RING;
    a slot holds a sample when its stamp matches). ``put_*`` fill them from decoded messages."""

    def __init__(self) -> None:
        z = np.zeros
        self.sens = z((RING, 9), np.int64)           # stamp, counts (4), current codes (4)
        self.enc = z((RING, 5), np.int64)            # stamp, counts (4)
        self.setp = z((RING, 5), np.int64)           # stamp, S_n (4)
        self.pay_stamp = np.full(RING, -1, np.int64)
        self.pay = z((RING, 7))                      # kg, dynamic constants (6)
        self.cmd_stamp = np.full(RING, -1, np.int64)
        self.cmd = z((RING, 5))                      # volts (4), drive enable
        self.pwm_meta = np.full((RING, 2), -1, np.int64)   # stamp, number of intervals
        self.pwm_starts = z((RING, 17), np.int64)
        self.pwm_codes = z((RING, 17), np.int64)
        self.pwm_duty = z((RING, 4))
        for a in (self.sens, self.enc, self.setp):
            a[:, 0] = -1

    def args(self) -> tuple:
        return (self.sens, self.enc, self.setp, self.pay_stamp, self.pay, self.cmd_stamp, self.cmd, self.pwm_meta,
                self.pwm_starts, self.pwm_codes, self.pwm_duty)

    def slot(self, kind: str, tick: int) -> tuple[np.ndarray, int]:
        """(stamp column, index) of the slot the sample of ``kind`` ("sensors", "encoder", "setpoint",
        "payload", "command", "pwm") stamped ``tick`` goes to; the slot holds it when they are equal."""
        if kind == "sensors":
            return self.sens[:, 0], tick % RING
        if kind == "encoder":
            return self.enc[:, 0], (tick // PERIODS[3]) % RING
        if kind == "setpoint":
            return self.setp[:, 0], (tick // PERIODS[0]) % RING
        if kind == "payload":
            return self.pay_stamp, (tick // PERIODS[0]) % RING
        if kind == "command":
            return self.cmd_stamp, (tick // PERIODS[1]) % RING
        if kind == "pwm":
            return self.pwm_meta[:, 0], tick % RING
        raise ValueError(f"unknown input kind {kind!r}")

    def holds(self, kind: str, tick: int) -> bool:
        """Is the sample of ``kind`` stamped ``tick`` in its slot?"""
        col, i = self.slot(kind, tick)
        return bool(col[i] == tick)

    def put_sensors(self, s) -> None:  # noqa: ANN001
        _, i = self.slot("sensors", s.tick)
        r = self.sens[i]
        r[0], r[1:5], r[5:9] = s.tick, s.counts, s.current_adc

    def put_encoder(self, e) -> None:  # noqa: ANN001
        _, i = self.slot("encoder", e.tick)
        r = self.enc[i]
        r[0], r[1:5] = e.tick, e.counts

    def put_setpoint(self, sp) -> None:  # noqa: ANN001
        _, i = self.slot("setpoint", sp.tick)
        r = self.setp[i]
        r[0], r[1:5] = sp.tick, sp.counts

    def put_payload(self, tick: int, kg: float, k: np.ndarray) -> None:
        _, i = self.slot("payload", tick)
        self.pay_stamp[i] = tick
        self.pay[i, 0], self.pay[i, 1:] = kg, k

    def put_command(self, c) -> None:  # noqa: ANN001
        _, i = self.slot("command", c.tick)
        self.cmd_stamp[i] = c.tick
        self.cmd[i, :4], self.cmd[i, 4] = c.volts, 1.0 if c.enabled else 0.0

    def put_pwm(self, s) -> None:  # noqa: ANN001
        _, i = self.slot("pwm", s.tick)
        n = len(s.starts_ns)
        self.pwm_meta[i] = s.tick, n
        self.pwm_starts[i, :n] = s.starts_ns
        self.pwm_codes[i, :n] = s.codes
        self.pwm_duty[i] = s.duty


class Events:
    """The deadline events of a real-time run (:func:`run`'s ``ev``): row 0 holds the count, rows
    1.. (input, tick, stamp, hit); :meth:`take` returns and clears them."""

    def __init__(self, n: int = 4096) -> None:
        self.ev = np.zeros((n + 1, 4), np.int64)

    def take(self) -> np.ndarray:
        n = int(self.ev[0, 0])
        out = self.ev[1:n + 1].copy()
        self.ev[0, 0] = 0
        return out


class Records:
    """The output buffer of :func:`run`: MCAP message records back to back, their offsets, channels,
    log times; ``io`` = [bytes used, records, diagnostics events]."""

    def __init__(self, ticks: int) -> None:
        n = N_SLOTS * max(ticks, 1) + 64
        self.buf = np.zeros(SLOT_BYTES * max(ticks, 1) + 65536, np.uint8)
        self.off = np.zeros(n, np.int64)
        self.cid = np.zeros(n, np.int64)
        self.ts = np.zeros(n, np.int64)
        self.io = np.zeros(3, np.int64)

    def clear(self) -> None:
        self.io[:] = 0

    def args(self) -> tuple:
        return self.buf, self.off, self.cid, self.ts, self.io


class Snapshots:
    """State copies of each block at its /diagnostics events (event e: ``state_of(block)[e]``)."""

    def __init__(self, n: int) -> None:
        self.block = np.zeros(n, np.int64)
        self.tick = np.zeros(n, np.int64)
        self.main = np.zeros(n, main_k.STATE)
        self.axis = np.zeros(n, axis_k.STATE)
        self.servo = np.zeros(n, servo_k.STATE)
        self.plant = np.zeros(n, plant_k.STATE)

    def args(self) -> tuple:
        return self.block, self.tick, self.main, self.axis, self.servo, self.plant

    def state(self, e: int) -> np.ndarray:
        """The copied state record of event ``e`` (shape (1,))."""
        arr = (self.plant, self.main, self.axis, self.servo)[int(self.block[e])]
        return arr[e:e + 1]


@numba.njit(cache=True, inline="always")
def _event(rt, ev, inp, tick, stamp, hit):  # pragma: no cover - compiled
    """Log the first use of sample ``stamp`` of deadline input ``inp`` at ``tick`` (real time only)."""
    if rt[RT_LOG] == 0 or rt[1 + inp] == stamp:
        return
    rt[1 + inp] = stamp
    n = ev[0, 0]
    if n + 1 < ev.shape[0]:
        ev[n + 1, 0], ev[n + 1, 1], ev[n + 1, 2], ev[n + 1, 3] = inp, tick, stamp, hit
        ev[0, 0] = n + 1


@numba.njit(cache=True, inline="always")
def _placeholder(buf, off, cid, ts, io, block, tick, tick_ns):  # pragma: no cover - compiled
    pos, nr = io[0], io[1]
    off[nr], cid[nr], ts[nr] = pos, DIAG_CID + block, tick * tick_ns
    _rec_head(buf, pos, DIAG_CID + block, tick * tick_ns, 0)
    io[0] = pos + REC_HEADER
    io[1] = nr + 1


@numba.njit(cache=True, inline="always")
def _record(buf, off, cid_arr, ts_arr, io, t, cids, ts, tm, vals, fbuf, fbytes):  # pragma: no cover - compiled
    if cids[t] < 0:       # a topic not recorded
        return
    nr = io[1]
    off[nr], cid_arr[nr], ts_arr[nr] = io[0], cids[t], ts
    io[0] = _fixed(buf, io[0], t, cids[t], ts, tm, vals, 0, fbuf, fbytes)
    io[1] = nr + 1


@numba.njit(cache=True)
def run(cur, end, until, max_ticks, loc, marks, hold, dly, rt, ev, tick_ns, periods, diag_ticks,
        main_p, main_s, sp_counts, sp_q_next, sp_q_des, sp_qd_des, sp_payload, kdyn,
        axis_p, axis_s, servo_p, servo_s, plant_p, plant_s,
        r_sens, r_enc, r_setp, r_pay_stamp, r_pay, r_cmd_stamp, r_cmd, r_pwm_meta, r_pwm_starts, r_pwm_codes,
        r_pwm_duty,
        tm, cids, rowf, buf, off, cid, ts_arr, io,
        snap_block, snap_tick, snap_main, snap_axis, snap_servo, snap_plant):  # pragma: no cover - compiled
    """Run from the cursor ``cur`` = [tick, phase] as far as the inputs allow (see the module docstring).

    ``end``: the last tick (every local block runs at it, the plant is not updated); ``until``: stop at
    the start of this tick (UNTIL); ``max_ticks``: at most this many ticks per call (FULL; the
    output buffers hold that many). ``periods`` (:data:`PERIODS`) and ``diag_ticks``
    (:data:`DIAG_TICKS`): the schedule's grids. ``loc`` int64 (5,): 1 where the block (PLANT, MAIN,
    AXIS, SERVO) is local; ``loc[4]`` 1: the servo no longer waits for external speed commands.
    ``marks`` (4,): the fault marks last seen; ``hold`` int64 (16,): the values held across calls
    (counts, current codes, the measured counts of the last main tick, S_n). ``dly`` int64 (2,):
    the link delays (ticks) of the plant's PWM and the servo's speed command (:data:`DLY_PWM`,
    :data:`DLY_CMD`): both are read from their rings at the stamp in force (local producers write
    there too), and before the first sample the plant's bridges are off and the servo holds its
    initial command. ``rt`` int64 (7,): 1 in :data:`RT_ON` for real time, where the deadline
    inputs of remote producers (:data:`EV_PWM`, :data:`EV_CMD`, :data:`EV_SETP`, :data:`EV_PAY`) are
    never waited for: a missing one is held (the last PWM schedule applied, the servo's last
    command, the previous setpoint, the current payload) and each sample's first use is logged in
    ``ev`` (:class:`Events`: input, tick, stamp, 1 hit / 0 miss) while ``rt[RT_LOG]`` is set (also in
    lockstep, where every use is a hit); ``rt[1:5]`` hold the last stamp logged per input.
    Returns DONE, WAIT, FULL, UNTIL or a negative error (ERRORS).
    """
    p_main, p_axis, p_cc, p_enc, p_js = periods[0], periods[1], periods[2], periods[3], periods[4]
    d_plant, d_main, d_axis, d_servo = diag_ticks[0], diag_ticks[1], diag_ticks[2], diag_ticks[3]
    counts = hold[0:4]
    codes = hold[4:8]
    meas = hold[8:12]
    sp = hold[12:16]
    js = np.zeros((7, 4))
    out_q = np.zeros(4)
    out_qd = np.zeros(4)
    vrow = np.zeros((1, 12))
    cmd = np.zeros(5)
    held_pwm = rt[5:6]                 # ring slot of the last PWM schedule applied (-1: none yet)
    off_starts = np.zeros(17, np.int64)
    off_codes = np.full(17, OFF_ROW, np.int64)
    fbuf = np.empty(1)
    fbytes = fbuf.view(np.uint8)
    ms, axs, svs = main_s[0], axis_s[0], servo_s[0]
    ran = 0
    while True:
        k, ph = cur[0], cur[1]
        ts = k * tick_ns
        if ph == 0:
            if k >= until:
                return UNTIL
            if ran >= max_ticks:
                return FULL
            # ---- plant outputs of Y(t_k)
            if loc[0] != 0:
                plant_k.sense(plant_p, plant_s, counts, codes)
                for i in range(4):
                    vrow[0, i] = counts[i]
                    vrow[0, 4 + i] = codes[i]
                _record(buf, off, cid, ts_arr, io, _SENS, cids, ts, tm, vrow, fbuf, fbytes)
                if k % p_enc == 0:
                    _record(buf, off, cid, ts_arr, io, _ENC, cids, ts, tm, vrow, fbuf, fbytes)
                if k % p_js == 0:
                    plant_k.joint_sample(plant_p, plant_s, js)
                    for i in range(4):
                        vrow[0, i], vrow[0, 4 + i], vrow[0, 8 + i] = js[0, i], js[1, i], js[6, i]
                    _record(buf, off, cid, ts_arr, io, _JS, cids, ts, tm, vrow, fbuf, fbytes)
                    for i in range(4):
                        vrow[0, i], vrow[0, 4 + i], vrow[0, 8 + i] = js[3, i], js[4, i], js[5, i]
                    _record(buf, off, cid, ts_arr, io, _MS, cids, ts, tm, vrow, fbuf, fbytes)
                    _record(buf, off, cid, ts_arr, io, _CLOCK, cids, ts, tm, vrow, fbuf, fbytes)
            cur[1] = 1
            ph = 1
        if ph == 1:
            # ---- main: the setpoint of the period, on the encoder counts of k - 80
            if loc[1] != 0 and k % p_main == 0 and k <= end:
                have_meas = k >= p_main
                if have_meas and loc[0] == 0:
                    j = ((k - p_main) // p_enc) % RING
                    if r_enc[j, 0] != k - p_main:
                        return WAIT
                    for i in range(4):
                        meas[i] = r_enc[j, 1 + i]
                kg = main_k.step(main_p, main_s, sp_counts, sp_q_next, sp_q_des, sp_qd_des, sp_payload, k,
                                 have_meas, k - p_main, meas, sp, out_q, out_qd)
                for i in range(4):
                    vrow[0, i] = sp[i]
                _record(buf, off, cid, ts_arr, io, _SETP, cids, ts, tm, vrow, fbuf, fbytes)
                vrow[0, 0] = kg
                _record(buf, off, cid, ts_arr, io, _PAY, cids, ts, tm, vrow, fbuf, fbytes)
                for i in range(4):
                    vrow[0, i], vrow[0, 4 + i] = out_q[i], out_qd[i]
                _record(buf, off, cid, ts_arr, io, _DES, cids, ts, tm, vrow, fbuf, fbytes)
                if loc[0] != 0:
                    for i in range(4):
                        meas[i] = counts[i]
                m = ms.tripped * 2 + ms.disabled
                if m != marks[1] or k % d_main == 0:
                    marks[1] = m
                    e = io[2]
                    snap_block[e], snap_tick[e] = 1, k
                    snap_main[e] = ms
                    io[2] = e + 1
                    _placeholder(buf, off, cid, ts_arr, io, 1, k, tick_ns)
            cur[1] = 2
            ph = 2
        if ph == 2:
            # ---- axis, on the encoder counts of k and the setpoint of the period
            if loc[2] != 0 and k % p_axis == 0 and k <= end:
                if loc[0] == 0:
                    j = (k // p_enc) % RING
                    if r_enc[j, 0] != k:
                        return WAIT
                if loc[1] == 0 and k % p_main == 0:
                    j = (k // p_main) % RING
                    if r_setp[j, 0] == k:
                        for i in range(4):
                            sp[i] = r_setp[j, 1 + i]
                        _event(rt, ev, EV_SETP, k, k, 1)
                    elif rt[RT_ON] != 0:       # held: the previous setpoint again (the axis stops at it)
                        _event(rt, ev, EV_SETP, k, k, 0)
                    else:
                        return WAIT
                if loc[0] == 0:
                    for i in range(4):
                        counts[i] = r_enc[(k // p_enc) % RING, 1 + i]
                if axis_k.step(axis_p, axis_s, k, counts, k % p_main == 0, sp) < 0:
                    return -3
                for i in range(4):
                    vrow[0, i], vrow[0, 4 + i] = axs.da[i], axs.volts[i]
                    vrow[0, 8 + i] = 1.0 if axs.enabled != 0 else 0.0
                _record(buf, off, cid, ts_arr, io, _SPD, cids, ts, tm, vrow, fbuf, fbytes)
                j = (k // p_axis) % RING        # the servo reads it from the ring, behind its delay
                r_cmd_stamp[j] = k
                for i in range(4):
                    r_cmd[j, i] = axs.volts[i]
                r_cmd[j, 4] = 1.0 if axs.enabled != 0 else 0.0
                m = axs.tripped
                if m != marks[2] or k % d_axis == 0:
                    marks[2] = m
                    e = io[2]
                    snap_block[e], snap_tick[e] = 2, k
                    snap_axis[e] = axs
                    io[2] = e + 1
                    _placeholder(buf, off, cid, ts_arr, io, 2, k, tick_ns)
            cur[1] = 3
            ph = 3
        if ph == 3:
            # ---- servo: Sensors(k) and the speed command in force at its speed and axis samples
            if loc[3] != 0 and k <= end:
                kc = k - dly[DLY_CMD]          # the command in force: stamp c = the axis sample of kc
                c = kc - kc % p_axis
                need_cmd = (k % p_cc == 0 or k % p_axis == 0) and kc >= 0
                if loc[0] == 0 and r_sens[k % RING, 0] != k:
                    return WAIT
                if need_cmd and loc[2] == 0 and loc[4] != 0:
                    need_cmd = False    # the stream was given up (watchdog): the held command stays
                if need_cmd:
                    j = (c // p_axis) % RING
                    if r_cmd_stamp[j] == c:
                        for i in range(5):
                            cmd[i] = r_cmd[j, i]
                        if loc[2] == 0:
                            _event(rt, ev, EV_CMD, k, c, 1)
                    elif rt[RT_ON] != 0 and loc[2] == 0:   # held: the servo keeps its last command
                        _event(rt, ev, EV_CMD, k, c, 0)
                        need_cmd = False
                    else:
                        return WAIT
                if loc[0] == 0:
                    for i in range(4):
                        counts[i], codes[i] = r_sens[k % RING, 1 + i], r_sens[k % RING, 5 + i]
                if servo_k.step(servo_p, servo_s, k, counts, codes, 1 if need_cmd else 0, cmd[:4],
                                1 if cmd[4] != 0 else 0) < 0:
                    return -2
                j = k % RING                   # the plant reads it from the ring, behind its delay
                r_pwm_meta[j, 0], r_pwm_meta[j, 1] = k, svs.nfti
                for f in range(svs.nfti):
                    r_pwm_starts[j, f], r_pwm_codes[j, f] = svs.starts[f], svs.codes[f]
                if k % p_cc == 0:
                    for i in range(4):
                        vrow[0, i], vrow[0, 4 + i] = svs.w_meas[i], svs.i_d[i]
                    _record(buf, off, cid, ts_arr, io, _CC, cids, ts, tm, vrow, fbuf, fbytes)
                if cids[9] >= 0:
                    nr = io[1]
                    off[nr], cid[nr], ts_arr[nr] = io[0], cids[9], ts
                    io[0] = _pwm_msg(buf, io[0], cids[9], ts, tm, svs.nfti, svs.starts, svs.codes, svs.pwm_duty,
                                     rowf, fbuf, fbytes)
                    io[1] = nr + 1
                m = 0
                if svs.tripped != 0 and svs.external_trip == 0:
                    for i in range(4):
                        m += svs.trip_kind[i] != 0
                elif svs.tripped != 0:
                    m = 1
                m = m * 2 + svs.disabled
                if m != marks[3] or k % d_servo == 0:
                    marks[3] = m
                    e = io[2]
                    snap_block[e], snap_tick[e] = 3, k
                    snap_servo[e] = svs
                    io[2] = e + 1
                    _placeholder(buf, off, cid, ts_arr, io, 3, k, tick_ns)
            cur[1] = 4
            ph = 4
        if ph == 4:
            # ---- plant update: the payload of the period, then [t_k, t_k+1) with the PWM of k
            if loc[0] != 0:
                pay_j = (k // p_main) % RING
                have_pay = k % p_main == 0 and (loc[1] != 0 or r_pay_stamp[pay_j] == k)
                if k % p_main == 0 and loc[1] == 0 and not have_pay and rt[RT_ON] == 0:
                    return WAIT
                kp = k - dly[DLY_PWM]          # the schedule in force was computed at kp
                pw_j = kp % RING
                have_pwm = kp >= 0 and r_pwm_meta[pw_j, 0] == kp
                if k < end and kp >= 0 and not have_pwm and rt[RT_ON] == 0:
                    return WAIT
                if k % p_main == 0 and loc[1] == 0:
                    _event(rt, ev, EV_PAY, k, k, 1 if have_pay else 0)
                if have_pay:
                    if loc[1] != 0:
                        row = k // p_main
                        plant_k.set_constants(plant_p, plant_s, kdyn[row], sp_payload[row])
                    else:
                        plant_k.set_constants(plant_p, plant_s, r_pay[pay_j, 1:], r_pay[pay_j, 0])
                if k % d_plant == 0:
                    e = io[2]
                    snap_block[e], snap_tick[e] = 0, k
                    snap_plant[e] = plant_s[0]
                    io[2] = e + 1
                    _placeholder(buf, off, cid, ts_arr, io, 0, k, tick_ns)
                if k >= end:
                    cur[1] = 5
                    return DONE
                if kp >= 0 and loc[3] == 0:
                    _event(rt, ev, EV_PWM, k, kp, 1 if have_pwm else 0)
                if kp < 0:                     # no schedule yet: every bridge off
                    ok = plant_k.advance(plant_p, plant_s, 1, off_starts, off_codes)
                elif have_pwm:
                    ok = plant_k.advance(plant_p, plant_s, r_pwm_meta[pw_j, 1], r_pwm_starts[pw_j],
                                         r_pwm_codes[pw_j])
                    held_pwm[0] = pw_j         # kept for a later miss (real time)
                else:                          # real time, missed: the last schedule applied again
                    hj = held_pwm[0]
                    if hj < 0:
                        ok = plant_k.advance(plant_p, plant_s, 1, off_starts, off_codes)
                    else:
                        ok = plant_k.advance(plant_p, plant_s, r_pwm_meta[hj, 1], r_pwm_starts[hj],
                                             r_pwm_codes[hj])
                if ok != plant_k.OK:
                    return -1
            elif k >= end:
                cur[1] = 5
                return DONE
            cur[0] = k + 1
            cur[1] = 0
            ran += 1
        if ph >= 5:
            return DONE
