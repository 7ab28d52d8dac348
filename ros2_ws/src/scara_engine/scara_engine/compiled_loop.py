"""Compiled closed loop of the in-process engine (scara_engine.compiled): every block in one call.

:func:`closed_loop` runs ticks ``k0 .. k1-1`` of the architecture's update order (plant sense,
axis, servo speed and current loop, PWM, FTI merge, plant advance) with the operations of the
Python cores written out in the same order (IEEE float64, no fastmath, so no FMA contraction):

- plant sense:  counts = floor(theta_m CPR / 2 pi); code = clamp(round_half_away(I / I_fs 2^(b-1)))
- axis (k % 8): r = S_{n-1} + round_half_away_div((j+1)(S_n - S_{n-1}), 10); PI (Eq. 17); D/A
- servo: A/D, pulse-count speed, PI speed, PI current (limit + conditional-integration anti-windup)
- PWM: centred pulses on the timer grid with dead and storage time, stable time sort, FTI merge
- plant: the very RK4 functions of :mod:`scara_plant.fast` (``_mech_constants``, ``_rk4``,
  ``derivative_kernel``), so the physics is the same compiled code as ``Plant.advance``.

Protections are evaluated (following error with its filter, overcurrent, I^2t, measured soft
limits, non-finite state); the first trip stops the block and is returned, the caller then
reruns the job with the reference engine. :func:`serialize_block` writes complete MCAP message
records (op 0x05) of one block into a byte buffer in the reference engine's publication order.
All functions are ``cache=True``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scara_plant.fast import _NM, _mech_constants, _rk4, derivative_kernel

__all__ = ["closed_loop", "serialize_block", "TRIP_NAMES", "CF", "CI", "CS"]

_NS = 1e-9

#: rows of the float constant table ``cf`` (4 axes each)
CF = dict(cpr=0, adc_fs=1, ax_rpc=2, ax_kp=3, ax_kit=4, ax_umax=5, da_fs=6, sp_kp=7, sp_kit=8, sp_umax=9,
          cu_kp=10, cu_kit=11, cu_umax=12, ad_w=13, spc=14, oc=15, i2t_k=16, i2t_trip=17, soft_lo=18,
          soft_hi=19, kt=20, soft_margin=21, n_rows=22)
#: scalar float constants ``cs``
CS = dict(dcv=0, da_vmax=1, ad_fs=2, duty_max=3, h_scale=4, two_pi=5, n=6)
#: scalar int constants ``ci``
CI = dict(adc_half=0, da_half=1, ad_half=2, points=3, main_ticks=4, pos_ticks=5, speed_ticks=6, fe_samples=7,
          fe_enabled=8, prot_enabled=9, h_max=10, res=11, dead=12, storage=13, tick_ns=14, c0=15, c1=16,
          averaged=17, js_ticks=18, soft_enabled=19, diag_ticks=20, n=21)
TRIP_NAMES = {0: "none", 1: "following_error", 2: "overcurrent/i2t", 3: "soft_limit", 4: "non_finite"}

# integer state slots ``si`` (rows of 4)
_PREV_SP, _SP, _PREV_C, _OVER, _AD, _SAT_S, _SAT_C, _MISC, _DA, _REFI, _ERRI = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10
#: shapes of the state arrays (floats, ints)
SF_ROWS, SI_ROWS = 11, 11
# float state slots ``sf`` (rows of 4)
_AX_X, _SP_X, _CU_X, _VOLTS, _WCMD, _WMEAS, _ID, _I2T, _WD = 0, 1, 2, 3, 4, 5, 6, 7, 8


@numba.njit(cache=True, fastmath=False)
def _rha(x):  # pragma: no cover - compiled
    """scara_common.converters.round_half_away (x finite)."""
    a = abs(x)
    n = math.floor(a)
    if a - n >= 0.5:
        n += 1.0
    return np.int64(n) if x >= 0 else -np.int64(n)


@numba.njit(cache=True, fastmath=False)
def _rha_div(num, den):  # pragma: no cover - compiled
    """round_half_away_div(num, den), den > 0, exact integers."""
    q = (2 * abs(num) + den) // (2 * den)
    return q if num >= 0 else -q


@numba.njit(cache=True, fastmath=False)
def _clamp_code(c, half):  # pragma: no cover - compiled
    lo = -half
    hi = half - 1
    return lo if c < lo else hi if c > hi else c


@numba.njit(cache=True, fastmath=False)
def _pi_step(e, x, kp, kit, umax, sat, out):  # pragma: no cover - compiled
    """scara_common.pi.PI.step_list with anti-windup (4 axes): out = y, x and sat updated."""
    for i in range(4):
        ei = e[i]
        u = kp[i] * ei + x[i]
        m = umax[i]
        if u > m:
            y = m
            s = 1
            push = ei > 0.0
        elif u < -m:
            y = -m
            s = 1
            push = ei < 0.0
        else:
            y = u
            s = 0
            push = False
        sat[i] = s
        if not push:
            xn = x[i] + kit[i] * ei
            x[i] = m if xn > m else -m if xn < -m else xn
        out[i] = y


@numba.njit(cache=True, fastmath=False)
def _pwm(duty_in, cs, ci, duty_out, starts, rows):  # pragma: no cover - compiled
    """scara_servo.pwm.PwmGenerator.schedule: limited duty, FTI starts and bridge rows; returns nfti."""
    return _pwm_into(duty_in, cs, ci, duty_out, starts, rows, np.empty(16, np.int64), np.empty(16, np.int64),
                     np.empty(16, np.int64), np.empty(4, np.int64))


@numba.njit(cache=True, fastmath=False)
def _pwm_into(duty_in, cs, ci, duty_out, starts, rows, ev_t, ev_i, ev_s, st):  # pragma: no cover - compiled
    """:func:`_pwm` with caller-owned event scratch (16,) x 3 and bridge state (4,) int64 (no allocation)."""
    m = cs[3]
    h_scale = cs[4]
    h_max = ci[10]
    res = ci[11]
    dead = ci[12]
    storage = ci[13]
    tick_ns = ci[14]
    ne = 0
    for i in range(4):
        x = duty_in[i]
        x = m if x > m else -m if x < -m else x
        duty_out[i] = x
    for i in range(4):
        x = duty_out[i]
        if x == 0.0:
            continue
        sgn = 1 if x > 0 else -1
        h = _rha((-x if x < 0 else x) * h_scale)
        if h > h_max:
            h = h_max
        w = h * res
        on_d = dead - w
        off_d = storage + w
        if off_d <= on_d:
            continue
        for c in (ci[15], ci[16]):
            if c + on_d < tick_ns:
                ev_t[ne] = c + on_d
                ev_i[ne] = i
                ev_s[ne] = sgn
                ne += 1
            if c + off_d < tick_ns:
                ev_t[ne] = c + off_d
                ev_i[ne] = i
                ev_s[ne] = 0
                ne += 1
    # stable insertion sort by time (list.sort(key=time) is stable)
    for a in range(1, ne):
        t = ev_t[a]
        ii = ev_i[a]
        ss = ev_s[a]
        b = a - 1
        while b >= 0 and ev_t[b] > t:
            ev_t[b + 1] = ev_t[b]
            ev_i[b + 1] = ev_i[b]
            ev_s[b + 1] = ev_s[b]
            b -= 1
        ev_t[b + 1] = t
        ev_i[b + 1] = ii
        ev_s[b + 1] = ss
    for q in range(4):
        st[q] = 0
    nf = 0
    cur = 0
    for e in range(ne):
        t = ev_t[e]
        if t != cur:
            if nf == 0 or not (rows[nf - 1, 0] == st[0] and rows[nf - 1, 1] == st[1]
                               and rows[nf - 1, 2] == st[2] and rows[nf - 1, 3] == st[3]):
                starts[nf] = cur
                for q in range(4):
                    rows[nf, q] = st[q]
                nf += 1
            cur = t
        st[ev_i[e]] = ev_s[e]
    if nf == 0 or not (rows[nf - 1, 0] == st[0] and rows[nf - 1, 1] == st[1]
                       and rows[nf - 1, 2] == st[2] and rows[nf - 1, 3] == st[3]):
        starts[nf] = cur
        for q in range(4):
            rows[nf, q] = st[q]
        nf += 1
    return nf


@numba.njit(cache=True, fastmath=False)
def closed_loop(k0, k1, end, y, sf, si, sp_counts, kdyn, p, cf, cs, ci, fe_lim,
                o_sens, o_nfti, o_starts, o_rows, o_duty, o_spd, o_cc, o_js, o_diag_s, o_diag_a,
                o_diag_y):  # pragma: no cover - compiled
    """Ticks k0..k1-1 (advance only while k < end). Returns (last tick done, trip code, trip tick).

    ``y`` (12,) plant state, ``sf``/``si`` (11, 4)/(8, 4) controller state (in/out). ``sp_counts``
    (n_periods, 4) setpoints S_n; ``kdyn`` (n_periods + 1, 6): row 0 the initial payload's constants,
    row n + 1 those set at tick 80 n. Outputs (block-relative rows): ``o_sens`` (n, 8) counts and
    current codes; ``o_nfti`` (n,), ``o_starts`` (n, 17), ``o_rows`` (n, 17, 4), ``o_duty`` (n, 4);
    ``o_spd`` (n8, 8) D/A codes and volts; ``o_cc`` (n5, 8) speed and I_d; ``o_js`` (n5, 28)
    [q, qd, qdd, theta_m, omega_m, tau_m, d11, d12, h0, h1, k-row, 0]; ``o_diag_s`` (nd, 40) servo,
    ``o_diag_a`` (nd, 28) axis, ``o_diag_y`` (nd, 13) plant state and k-row at diagnostic ticks.
    """
    cpr = cf[0]
    adc_fs = cf[1]
    two_pi = cs[5]
    dcv = cs[0]
    adc_half = ci[0]
    da_half = ci[1]
    ad_half = ci[2]
    points = ci[3]
    main_ticks = ci[4]
    pos_ticks = ci[5]
    speed_ticks = ci[6]
    tick_ns = ci[14]
    js_ticks = ci[18]
    diag_ticks = ci[20]
    m = np.empty(_NM)
    va = np.empty(4)
    e = np.empty(4)
    out4 = np.empty(4)
    i_meas = np.empty(4)
    v_d = np.empty(4)
    duty = np.empty(4)
    counts = np.empty(4, np.int64)
    codes = np.empty(4, np.int64)
    dy = np.empty(12)
    zeros4 = np.zeros(4)
    sat_scratch = np.zeros(4, np.int64)
    ev_t = np.empty(16, np.int64)
    ev_i = np.empty(16, np.int64)
    ev_s = np.empty(16, np.int64)
    ev_st = np.empty(4, np.int64)
    kcur = si[_MISC, 1]
    _mech_constants(p, kdyn[kcur], m)
    for k in range(k0, k1):
        r = k - k0
        # 1. plant sense
        for i in range(4):
            counts[i] = np.int64(math.floor(y[4 + i] * cpr[i] / two_pi))
            codes[i] = _clamp_code(_rha(y[i] / adc_fs[i] * adc_half), adc_half)
            o_sens[r, i] = float(counts[i])
            o_sens[r, 4 + i] = float(codes[i])
        if ci[19] != 0:   # measured soft limits, widened by two encoder counts (the reference checks
            for i in range(4):   # the joint position of the counts at main ticks: within one count of q)
                q = y[4 + i] / p[0, i]
                if not (cf[18, i] <= q - cf[21, i] and q + cf[21, i] <= cf[19, i]):
                    return k, 3, k
        if k % js_ticks == 0:
            jr = (k - k0) // js_ticks
            derivative_kernel(y, zeros4, p, kdyn[kcur], dy)
            for i in range(4):
                fr = y[8 + i] * p[8, i]
                o_js[jr, i] = y[4 + i] / p[0, i]
                o_js[jr, 4 + i] = fr / p[0, i]
                o_js[jr, 8 + i] = dy[8 + i] / p[0, i]
                o_js[jr, 12 + i] = y[4 + i]
                o_js[jr, 16 + i] = fr
                o_js[jr, 20 + i] = p[3, i] * y[i]
            q1 = o_js[jr, 1]
            c2 = math.cos(q1)
            kk = kdyn[kcur]
            o_js[jr, 24] = kk[0] + 2.0 * kk[1] * c2
            o_js[jr, 25] = kk[2] + kk[1] * c2
            h = kk[1] * math.sin(q1)
            qd0 = o_js[jr, 4]
            qd1 = o_js[jr, 5]
            o_js[jr, 26] = -h * (2.0 * qd0 * qd1 + qd1 * qd1)
            o_js[jr, 27] = h * qd0 * qd0
        # 2. main: the payload of the period from this tick on
        if k % main_ticks == 0:
            kcur = k // main_ticks + 1
            si[_MISC, 1] = kcur
            _mech_constants(p, kdyn[kcur], m)
        # 3. axis
        if k % pos_ticks == 0:
            n = k // main_ticks
            if k % main_ticks == 0:
                if si[_MISC, 2] != 0:       # a setpoint is held: it becomes S_{n-1}
                    for i in range(4):
                        si[_PREV_SP, i] = si[_SP, i]
                for i in range(4):
                    si[_SP, i] = sp_counts[n, i]
                si[_MISC, 2] = 1
            j = (k % main_ticks) // pos_ticks
            for i in range(4):
                a = si[_PREV_SP, i]
                ref = a + _rha_div((j + 1) * (si[_SP, i] - a), points)
                err = ref - counts[i]
                si[_REFI, i] = ref
                si[_ERRI, i] = err
                e[i] = err * cf[2, i]
            if ci[8] != 0:
                tripped = False
                for i in range(4):
                    if abs(si[_ERRI, i]) > fe_lim[i]:
                        si[_OVER, i] += 1
                    else:
                        si[_OVER, i] = 0
                    if si[_OVER, i] >= ci[7]:
                        tripped = True
                if tripped:
                    return k, 1, k
            _pi_step(e, sf[_AX_X], cf[3], cf[4], cf[5], sat_scratch, out4)
            sr = (k - k0) // pos_ticks
            for i in range(4):
                sf[_WD, i] = out4[i]
                c = _clamp_code(_rha(out4[i] / cf[6, i] * da_half), da_half)
                si[_DA, i] = c
                o_spd[sr, i] = float(c)
                v = c * cs[1] / da_half
                o_spd[sr, 4 + i] = v
                sf[_VOLTS, i] = v
            si[_MISC, 0] = 1
        # 4-5. servo
        if si[_MISC, 3] == 0:           # first tick: the speed window starts here
            for i in range(4):
                si[_PREV_C, i] = counts[i]
            si[_MISC, 3] = 1
        for i in range(4):
            i_meas[i] = codes[i] * cf[1, i] / adc_half
        if ci[9] != 0:
            over = False
            for i in range(4):
                ii = i_meas[i]
                sf[_I2T, i] += (ii * ii - sf[_I2T, i]) * cf[16, i]
                if abs(ii) > cf[15, i]:
                    over = True
                elif sf[_I2T, i] > cf[17, i]:
                    over = True
            if over:
                return k, 2, k
        if k % speed_ticks == 0:
            for i in range(4):
                c = _clamp_code(_rha(sf[_VOLTS, i] / cs[2] * ad_half), ad_half)
                si[_AD, i] = c
                sf[_WCMD, i] = c / ad_half * cf[13, i]
                sf[_WMEAS, i] = (counts[i] - si[_PREV_C, i]) * cf[14, i]
                si[_PREV_C, i] = counts[i]
                e[i] = sf[_WCMD, i] - sf[_WMEAS, i]
            _pi_step(e, sf[_SP_X], cf[7], cf[8], cf[9], si[_SAT_S], out4)
            for i in range(4):
                sf[_ID, i] = out4[i]
            cr = (k - k0) // speed_ticks
            for i in range(4):
                o_cc[cr, i] = sf[_WMEAS, i]
                o_cc[cr, 4 + i] = sf[_ID, i]
        for i in range(4):
            e[i] = sf[_ID, i] - i_meas[i]
        _pi_step(e, sf[_CU_X], cf[10], cf[11], cf[12], si[_SAT_C], v_d)
        for i in range(4):
            duty[i] = v_d[i] / dcv
        nf = _pwm_into(duty, cs, ci, o_duty[r], o_starts[r], o_rows[r], ev_t, ev_i, ev_s, ev_st)
        o_nfti[r] = nf
        if k % diag_ticks == 0:
            dr = (k - k0) // diag_ticks
            ds = o_diag_s[dr]
            for i in range(4):
                ds[i] = si[_AD, i]
                ds[4 + i] = sf[_WCMD, i]
                ds[8 + i] = sf[_WMEAS, i]
                ds[12 + i] = sf[_ID, i]
                ds[16 + i] = i_meas[i]
                ds[20 + i] = v_d[i]
                ds[24 + i] = duty[i]
                ds[28 + i] = si[_SAT_S, i]
                ds[32 + i] = si[_SAT_C, i]
                ds[36 + i] = sf[_I2T, i]
            da = o_diag_a[dr]
            da[0] = nf
            da[1] = si[_MISC, 0]
            for i in range(4):
                da[4 + i] = si[_SP, i]
                da[8 + i] = si[_REFI, i]
                da[12 + i] = si[_ERRI, i]
                da[16 + i] = sf[_WD, i]
                da[20 + i] = si[_DA, i]
            for i in range(12):
                o_diag_y[dr, i] = y[i]
            o_diag_y[dr, 12] = kcur
        if k >= end:
            return k, 0, -1
        # 6. plant advance over the fine time intervals (coded kernels of scara_plant.fast)
        if ci[17] == 0:
            for jf in range(nf):
                stop = o_starts[r, jf + 1] if jf + 1 < nf else tick_ns
                dt = (stop - o_starts[r, jf]) * _NS
                for i in range(4):
                    va[i] = o_rows[r, jf, i] * dcv
                _rk4(y, va, dt, p, m)
        else:
            for i in range(4):
                on_ns = 0
                for jf in range(nf):
                    stop = o_starts[r, jf + 1] if jf + 1 < nf else tick_ns
                    on_ns += o_rows[r, jf, i] * (stop - o_starts[r, jf])
                va[i] = float(on_ns) * dcv / tick_ns
            _rk4(y, va, tick_ns * _NS, p, m)
        for i in range(12):
            if not (abs(y[i]) < 1e300):
                return k, 4, k
    return k1 - 1, 0, -1


# --------------------------------------------------------------------------- serialisation

#: fixed-layout topics of :func:`serialize_block` (template index) and the variable /scara/pwm
T_SENS, T_JS, T_MS, T_CLOCK, T_SETP, T_PAY, T_DES, T_SPD, T_CC, T_PWM = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
N_FIXED = 9
#: blob slots (Python-encoded messages) in a tick: after the main block, the axis, the servo
SLOT_MAIN, SLOT_AXIS, SLOT_SERVO = 1, 2, 3
REC_HEADER = 31   # MCAP message record: op (1), length (8), channel (2), sequence (4), log time (8), publish time (8)


@numba.njit(cache=True, fastmath=False)
def _u(buf, pos, v, nbytes):  # pragma: no cover - compiled
    """Little-endian unsigned integer of ``nbytes`` at ``pos``."""
    for b in range(nbytes):
        buf[pos + b] = (v >> (8 * b)) & 0xFF


@numba.njit(cache=True, fastmath=False)
def _rec_head(buf, pos, cid, ts, dlen):  # pragma: no cover - compiled
    buf[pos] = 0x05
    _u(buf, pos + 1, 22 + dlen, 8)
    _u(buf, pos + 9, cid, 2)
    _u(buf, pos + 11, 0, 4)
    _u(buf, pos + 15, ts, 8)
    _u(buf, pos + 23, ts, 8)


@numba.njit(cache=True, fastmath=False)
def _stamp(buf, dpos, ts):  # pragma: no cover - compiled
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) right after the encapsulation header."""
    _u(buf, dpos + 4, ts // 1_000_000_000, 4)
    _u(buf, dpos + 8, ts % 1_000_000_000, 4)


@numba.njit(cache=True, fastmath=False)
def _fixed(buf, pos, t, cid, ts, tmpl, tmpl_off, tmpl_len, slots, vals, row, fbuf, fbytes):  # pragma: no cover
    """One fixed-layout message (template ``t`` with its float64 slots from ``vals[row]``); returns the end."""
    n = tmpl_len[t]
    _rec_head(buf, pos, cid, ts, n)
    d = pos + REC_HEADER
    o = tmpl_off[t]
    buf[d:d + n] = tmpl[o:o + n]
    _stamp(buf, d, ts)
    for s in range(slots.shape[1]):
        off = slots[t, s]
        if off < 0:
            break
        fbuf[0] = vals[row, s]
        for b in range(8):
            buf[d + off + b] = fbytes[b]
    return d + n


@numba.njit(cache=True, fastmath=False)
def _f64(buf, q, v, fbuf, fbytes):  # pragma: no cover - compiled
    fbuf[0] = v
    for b in range(8):
        buf[q + b] = fbytes[b]
    return q + 8


@numba.njit(cache=True, fastmath=False)
def _pwm_msg(buf, pos, cid, ts, tmpl, tmpl_off, tmpl_len, nf, starts, rows, duty, fbuf, fbytes):  # pragma: no cover
    """/scara/pwm (trajectory_msgs/JointTrajectory) as scara_record.cdr writes it; returns the end."""
    d = pos + REC_HEADER
    o = tmpl_off[T_PWM]
    n = tmpl_len[T_PWM]
    buf[d:d + n] = tmpl[o:o + n]
    _stamp(buf, d, ts)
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
        for i in range(4):
            q = _f64(buf, q, float(rows[j, i]), fbuf, fbytes)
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
    _rec_head(buf, pos, cid, ts, q - d)
    return q


@numba.njit(cache=True, fastmath=False)
def serialize_block(k0, k1, tick_ns, periods, cids, tmpl, tmpl_off, tmpl_len, slots, v_sens, v_js, v_ms, v_setp,
                    v_pay, v_des, v_spd, v_cc, nfti, starts, rows, duty, blob, blob_off, blob_len, blob_tick,
                    blob_slot, blob_cid, buf, rec_off, rec_cid, rec_ts):  # pragma: no cover - compiled
    """MCAP message records of ticks k0..k1-1 into ``buf`` in the reference engine's order.

    ``periods[t]`` (ticks) and ``cids[t]`` (MCAP channel ids) per template topic t (T_*); the value
    arrays are block-relative (row = (k - k0) // period); ``blob*`` are pre-serialised CDR messages
    (diagnostics) with their tick, slot (SLOT_*) and channel, sorted by (tick, slot). Returns
    (bytes written, messages written); ``rec_off``/``rec_cid``/``rec_ts`` get each record's offset,
    channel id and log time.
    """
    fbuf = np.empty(1)
    fbytes = fbuf.view(np.uint8)
    pos = 0
    nm = 0
    bi = 0
    nb = blob_tick.shape[0]
    for k in range(k0, k1):
        ts = k * tick_ns
        r = k - k0
        # sensors
        rec_off[nm] = pos
        rec_cid[nm] = cids[T_SENS]
        rec_ts[nm] = ts
        nm += 1
        pos = _fixed(buf, pos, T_SENS, cids[T_SENS], ts, tmpl, tmpl_off, tmpl_len, slots, v_sens, r // periods[T_SENS],
                     fbuf, fbytes)
        if k % periods[T_JS] == 0:
            for t in (T_JS, T_MS, T_CLOCK):
                rec_off[nm] = pos
                rec_cid[nm] = cids[t]
                rec_ts[nm] = ts
                nm += 1
                vv = v_js if t == T_JS else v_ms
                pos = _fixed(buf, pos, t, cids[t], ts, tmpl, tmpl_off, tmpl_len, slots, vv, r // periods[t],
                             fbuf, fbytes)
        if k % periods[T_SETP] == 0:
            for t in (T_SETP, T_PAY, T_DES):
                rec_off[nm] = pos
                rec_cid[nm] = cids[t]
                rec_ts[nm] = ts
                nm += 1
                vv = v_setp if t == T_SETP else v_pay if t == T_PAY else v_des
                pos = _fixed(buf, pos, t, cids[t], ts, tmpl, tmpl_off, tmpl_len, slots, vv, r // periods[t],
                             fbuf, fbytes)
        for slot in range(1, 4):
            if slot == SLOT_AXIS and k % periods[T_SPD] == 0:
                rec_off[nm] = pos
                rec_cid[nm] = cids[T_SPD]
                rec_ts[nm] = ts
                nm += 1
                pos = _fixed(buf, pos, T_SPD, cids[T_SPD], ts, tmpl, tmpl_off, tmpl_len, slots, v_spd,
                             r // periods[T_SPD], fbuf, fbytes)
            if slot == SLOT_SERVO:
                if k % periods[T_CC] == 0:
                    rec_off[nm] = pos
                    rec_cid[nm] = cids[T_CC]
                    rec_ts[nm] = ts
                    nm += 1
                    pos = _fixed(buf, pos, T_CC, cids[T_CC], ts, tmpl, tmpl_off, tmpl_len, slots, v_cc,
                                 r // periods[T_CC], fbuf, fbytes)
                rec_off[nm] = pos
                rec_cid[nm] = cids[T_PWM]
                rec_ts[nm] = ts
                nm += 1
                pos = _pwm_msg(buf, pos, cids[T_PWM], ts, tmpl, tmpl_off, tmpl_len, nfti[r], starts[r], rows[r],
                               duty[r], fbuf, fbytes)
            while bi < nb and blob_tick[bi] == k and blob_slot[bi] == slot:
                n = blob_len[bi]
                rec_off[nm] = pos
                rec_cid[nm] = blob_cid[bi]
                rec_ts[nm] = ts
                nm += 1
                _rec_head(buf, pos, blob_cid[bi], ts, n)
                d = pos + REC_HEADER
                o = blob_off[bi]
                buf[d:d + n] = blob[o:o + n]
                pos = d + n
                bi += 1
    return pos, nm
