"""The compiled closed loop: the blocks' own kernels called in the schedule's order, ticks k0..k1-1.

:func:`closed_loop` does, at every tick k, what :class:`scara_common.composition.Runner` does with
the Python faces of the blocks, in the same update order (scara_engine.graph.ORDER, checked by
:func:`check_order`): plant outputs (``scara_plant.kernel.sense``, ``joint_sample``), main
(``scara_main.kernel.step`` on the sensors of k - 80), axis (``scara_axis.kernel.step``), servo
(``scara_servo.kernel.step``), plant update (payload, ``scara_plant.kernel.advance``). No law is
written here: the loop only moves values between the kernels and into the output arrays the
recorder serialises (scara_record.records), and copies a block's state record whenever its
/diagnostics are due (its grid, or the tick on which its fault mark changed).
"""

from __future__ import annotations

import numba
import numpy as np
from scara_axis import kernel as axis_k
from scara_main import kernel as main_k
from scara_plant import kernel as plant_k
from scara_servo import kernel as servo_k

from scara_engine.graph import ORDER

__all__ = ["closed_loop", "check_order", "Outputs", "PERIOD", "SLOT"]

#: the loop's fixed structure (update order and the block periods it assumes), checked against the
#: schedule at import: phase kinds in order, each with its block
_ORDER = (("plant", "output"), ("main", "step"), ("axis", "step"), ("servo", "step"), ("plant", "update"))
#: diagnostics slots: the position of each block's /diagnostics within a tick's messages
SLOT = {"main": 0, "axis": 1, "servo": 2, "plant": 3}
_SLOTS = np.array([SLOT[b] for b in ("main", "axis", "servo", "plant")], np.int64)


def check_order() -> dict[str, int]:
    """The block periods of the schedule; raises if the derived update order is not the loop's."""
    got = tuple((ph.block, ph.kind) for ph in ORDER)
    if got != _ORDER:
        raise RuntimeError(f"the compiled loop runs {_ORDER}, the schedule derives {got}")
    return {ph.block: ph.schedule.period for ph in ORDER}


PERIOD = check_order()


class Outputs:
    """Per-block output arrays of :func:`closed_loop` for ``n`` ticks (rows block-relative)."""

    def __init__(self, n: int, js_period: int, diag_max: int) -> None:
        p = PERIOD
        self.sens = np.zeros((n, 8))                       # counts, current codes
        self.enc = np.zeros((-(-n // p["axis"]), 4))       # encoder counts every 1.6 ms
        self.js = np.zeros((-(-n // js_period), 12))       # q, qd, tau_link
        self.ms = np.zeros((-(-n // js_period), 12))       # theta_m, omega_m, tau_m
        nm = -(-n // p["main"])
        self.setp = np.zeros((nm, 4))                      # S_n
        self.pay = np.zeros((nm, 1))                       # kg
        self.des = np.zeros((nm, 8))                       # q_des, qd_des
        self.spd = np.zeros((-(-n // p["axis"]), 12))      # D/A codes, volts, drive enable
        self.cc = np.zeros((-(-n // 5), 8))                # speed, I_d
        self.nfti = np.zeros(n, np.int64)
        self.starts = np.zeros((n, 17), np.int64)
        self.codes = np.zeros((n, 17), np.int64)
        self.duty = np.zeros((n, 4))
        self.diag_tick = np.zeros(diag_max, np.int64)      # /diagnostics events: tick, slot, snapshot row
        self.diag_slot = np.zeros(diag_max, np.int64)
        self.diag_row = np.zeros(diag_max, np.int64)
        self.main_snap = np.zeros(diag_max, main_k.STATE)
        self.axis_snap = np.zeros(diag_max, axis_k.STATE)
        self.servo_snap = np.zeros(diag_max, servo_k.STATE)
        self.plant_snap = np.zeros(diag_max, plant_k.STATE)

    def args(self) -> tuple:
        return (self.sens, self.enc, self.js, self.ms, self.setp, self.pay, self.des, self.spd, self.cc, self.nfti,
                self.starts,
                self.codes, self.duty, self.diag_tick, self.diag_slot, self.diag_row, self.main_snap, self.axis_snap,
                self.servo_snap, self.plant_snap)


@numba.njit(cache=True)
def _main_mark(s):  # pragma: no cover - compiled
    return s.tripped * 2 + s.disabled


@numba.njit(cache=True)
def _servo_mark(s):  # pragma: no cover - compiled
    n = 0
    if s.tripped != 0 and s.external_trip == 0:
        for i in range(4):
            n += s.trip_kind[i] != 0
    elif s.tripped != 0:
        n = 1
    return n * 2 + s.disabled


@numba.njit(cache=True)
def closed_loop(k0, k1, end, periods, js_period, diag_ticks, slots, marks, scratch,
                main_p, main_s, sp_counts, sp_q_next, sp_q_des, sp_qd_des, sp_payload, kdyn,
                axis_p, axis_s, servo_p, servo_s, plant_p, plant_s,
                o_sens, o_enc, o_js, o_ms, o_setp, o_pay, o_des, o_spd, o_cc, o_nfti, o_starts, o_codes, o_duty,
                d_tick, d_slot, d_row, main_snap, axis_snap, servo_snap, plant_snap):  # pragma: no cover
    """Ticks k0..k1-1 (the plant is not updated at ``end``). Returns (last tick, n diag events, error):
    error 0, 1 plant state not finite, 2 servo loop error not finite, 3 axis error not finite.

    ``periods`` int64 (4,): main, axis, servo speed loop, plant (ticks); ``diag_ticks`` (4,): the
    /diagnostics grid of main, axis, servo, plant; ``marks`` (4,) the fault marks last seen (in/out);
    ``scratch`` int64 (16,): counts, codes, measured counts of the last main tick, S_n (in/out).
    Each block's kernel records are passed as (params, state); the main controller's table as its
    columns with ``kdyn`` (rows, 6) the plant's dynamic constants of each row's payload.
    """
    p_main, p_axis, p_speed = periods[0], periods[1], periods[2]
    counts = scratch[0:4]
    codes = scratch[4:8]
    measured = scratch[8:12]
    sp = scratch[12:16]
    js = np.zeros((7, 4))
    out_q = np.zeros(4)
    out_qd = np.zeros(4)
    cmd_volts = np.zeros(4)
    have_measured = k0 > 0
    nd = 0
    ms = main_s[0]
    axs = axis_s[0]
    svs = servo_s[0]
    for k in range(k0, k1):
        r = k - k0
        # plant outputs of Y(t_k)
        plant_k.sense(plant_p, plant_s, counts, codes)
        for i in range(4):
            o_sens[r, i] = counts[i]
            o_sens[r, 4 + i] = codes[i]
        if k % p_axis == 0:
            for i in range(4):
                o_enc[r // p_axis, i] = counts[i]
        if k % js_period == 0:
            jr = r // js_period
            plant_k.joint_sample(plant_p, plant_s, js)
            for i in range(4):
                o_js[jr, i] = js[0, i]
                o_js[jr, 4 + i] = js[1, i]
                o_js[jr, 8 + i] = js[6, i]
                o_ms[jr, i] = js[3, i]
                o_ms[jr, 4 + i] = js[4, i]
                o_ms[jr, 8 + i] = js[5, i]
        # main: the setpoint of the period, on the sensors of k - 80
        if k % p_main == 0:
            row = k // p_main
            kg = main_k.step(main_p, main_s, sp_counts, sp_q_next, sp_q_des, sp_qd_des, sp_payload, k,
                             have_measured, k - p_main, measured, sp, out_q, out_qd)
            mr = r // p_main
            for i in range(4):
                o_setp[mr, i] = sp[i]
                o_des[mr, i] = out_q[i]
                o_des[mr, 4 + i] = out_qd[i]
                measured[i] = counts[i]
            o_pay[mr, 0] = kg
            have_measured = True
            m = _main_mark(ms)
            if m != marks[0] or k % diag_ticks[0] == 0:
                marks[0] = m
                main_snap[nd] = ms
                d_tick[nd], d_slot[nd], d_row[nd] = k, slots[0], row
                nd += 1
        # axis
        have_cmd = False
        if k % p_axis == 0:
            if axis_k.step(axis_p, axis_s, k, counts, k % p_main == 0, sp) < 0:
                return k, nd, 3
            ar = r // p_axis
            for i in range(4):
                o_spd[ar, i] = axs.da[i]
                o_spd[ar, 4 + i] = axs.volts[i]
                o_spd[ar, 8 + i] = 1.0 if axs.enabled != 0 else 0.0
                cmd_volts[i] = axs.volts[i]
            m = axs.tripped
            if m != marks[1] or k % diag_ticks[1] == 0:
                marks[1] = m
                axis_snap[nd] = axs
                d_tick[nd], d_slot[nd], d_row[nd] = k, slots[1], 0
                nd += 1
        # servo: the held speed command at its speed and axis samples
        have_cmd = k % p_speed == 0 or k % p_axis == 0
        if servo_k.step(servo_p, servo_s, k, counts, codes, have_cmd, cmd_volts, axs.enabled) < 0:
            return k, nd, 2
        if k % p_speed == 0:
            cr = r // p_speed
            for i in range(4):
                o_cc[cr, i] = svs.w_meas[i]
                o_cc[cr, 4 + i] = svs.i_d[i]
        nf = svs.nfti
        o_nfti[r] = nf
        for j in range(nf):
            o_starts[r, j] = svs.starts[j]
            o_codes[r, j] = svs.codes[j]
        for i in range(4):
            o_duty[r, i] = svs.pwm_duty[i]
        m = _servo_mark(svs)
        if m != marks[2] or k % diag_ticks[2] == 0:
            marks[2] = m
            servo_snap[nd] = svs
            d_tick[nd], d_slot[nd], d_row[nd] = k, slots[2], 0
            nd += 1
        # plant update: the payload of the period, then [t_k, t_k+1)
        if k % p_main == 0:
            row = k // p_main
            plant_k.set_constants(plant_p, plant_s, kdyn[row], sp_payload[row])
        if k % diag_ticks[3] == 0:
            plant_snap[nd] = plant_s[0]
            d_tick[nd], d_slot[nd], d_row[nd] = k, slots[3], 0
            nd += 1
        if k >= end:
            return k, nd, 0
        if plant_k.advance(plant_p, plant_s, nf, svs.starts, svs.codes) != plant_k.OK:
            return k, nd, 1
    return k1 - 1, nd, 0
