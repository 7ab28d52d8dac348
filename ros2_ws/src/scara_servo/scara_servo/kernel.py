"""The servo driver's step, once: a compiled function over its parameter and state records.

Section III.3. Every 0.2 ms tick k (docs/architecture.md, update order steps 4-5):

- drive enable: a speed command of tick k with ``enabled`` False (the axis controller tripped)
  disables the driver before anything else (PWM off from this tick on);
- current A/D: I = code * I_fs / 2^(bits-1);
- protections on I (docs/faults.md): I^2t X += (I^2 - X) T3 / tau (always), then, unless already
  tripped, |I| > overcurrent_A or X > I_rated^2 trips (latched; PWM off);
- speed loop, k % 5 == 0 (T2 = 1.0 ms): w_cmd = A/D(held speed command volts) (rad/s motor),
  w_meas = (counts(k) - counts(k-5)) * 2 pi / (CPR T2), I_d = PI_speed(w_cmd - w_meas), limited
  to +-current_limit_A (anti-windup, scara_common.pi);
- current loop: V_d = PI_current(I_d - I), limited to +-DCV; duty = V_d / DCV;
  PWM generator (scara_servo.pwm) -> the fine time intervals of [t_k, t_k+1).

In the safe state (tripped or disabled) the bridges freewheel (one interval, all states 0), the
loops are stopped (I_d = V_d = 0, integrators cleared) and the speed is still measured.

:data:`PARAMS` and :data:`STATE` name every field; :func:`step` is the kernel the Python class
(:class:`scara_servo.driver.ServoDriver`), the nodes and the compiled engine all run;
:func:`status` and :func:`trip_faults` read a state record (pure functions, no kernel call).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scara_common.converters import clamp_code, rha
from scara_common.faults import Fault
from scara_common.params import AXES, RobotParams
from scara_common.pi import pi_step
from scara_common.timebase import CURRENT_TICKS, SPEED_TICKS, TICK_NS

from scara_servo.pwm import MAX_EVENTS, MAX_FTI, PWM_PARAMS, merge_edges, motor_edges, pwm_params

__all__ = ["PARAMS", "STATE", "make_params", "new_state", "step", "status", "trip_faults", "OK", "TRIPPED",
           "KIND_NONE", "KIND_OVERCURRENT", "KIND_I2T", "OFF_CODE"]

#: step results: nothing new / a protection tripped on this tick; a negative value -1 - i: the
#: error of axis i's loop is not finite (the step is abandoned)
OK, TRIPPED = 0, 1
#: per-axis trip kind
KIND_NONE, KIND_OVERCURRENT, KIND_I2T = 0, 1, 2
#: row code of the all-freewheel row (0, 0, 0, 0)
OFF_CODE = 40

PARAMS = np.dtype([
    ("speed_ticks", "i8"),             # speed-loop period (ticks)
    ("dcv", "f8"),                     # bus voltage DCV (V)
    ("adc_half", "i8"),                # current A/D: 2^(bits-1)
    ("adc_fs", "f8", (4,)),            # current A/D full scale (A)
    ("ad_half", "i8"),                 # speed-command A/D: 2^(bits-1)
    ("ad_fs", "f8"),                   # its full scale Vmax (V)
    ("w_max", "f8", (4,)),             # motor speed at +-Vmax (rad/s)
    ("speed_per_count", "f8", (4,)),   # 2 pi / (CPR T2): rad/s per count of difference
    ("sp_kp", "f8", (4,)), ("sp_kit", "f8", (4,)), ("sp_umax", "f8", (4,)),   # speed PI (A per rad/s, Ki T, limit A)
    ("sp_aw", "i8"),                   # 1: the speed PI's anti-windup is on (0: naive, for comparisons)
    ("cu_kp", "f8", (4,)), ("cu_kit", "f8", (4,)), ("cu_umax", "f8", (4,)),   # current PI (V per A, Ki T, limit V)
    ("protect", "i8"),                 # 1: overcurrent and I^2t are armed
    ("overcurrent_A", "f8", (4,)),
    ("i2t_k", "f8", (4,)),             # T3 / tau
    ("i2t_trip", "f8", (4,)),          # I_rated^2 (A^2)
    ("pwm", PWM_PARAMS),
], align=True)

STATE = np.dtype([
    ("last_tick", "i8"),               # last tick stepped (-1: none)
    ("have_prev", "i8"), ("prev_counts", "i8", (4,)),   # counts of the speed window's start
    ("have_command", "i8"), ("volts", "f8", (4,)),      # held analog speed command (V)
    ("ad_codes", "i8", (4,)),
    ("w_cmd", "f8", (4,)), ("w_meas", "f8", (4,)),      # rad/s motor
    ("i_d", "f8", (4,)), ("i_meas", "f8", (4,)),        # A
    ("v_d", "f8", (4,)), ("duty", "f8", (4,)),          # V, V_d / DCV (before the PWM limit)
    ("sp_x", "f8", (4,)), ("sp_sat", "i8", (4,)),       # speed PI integrator, saturation
    ("cu_x", "f8", (4,)), ("cu_sat", "i8", (4,)),       # current PI
    ("i2t", "f8", (4,)),                                # X (A^2)
    ("tripped", "i8"), ("trip_tick", "i8"), ("external_trip", "i8"),
    ("trip_kind", "i8", (4,)), ("trip_value", "f8", (4,)),   # per axis: KIND_*, current A or X A^2
    ("disabled", "i8"), ("disabled_tick", "i8"),        # disabled from outside (drive enable off)
    ("nfti", "i8"), ("starts", "i8", (MAX_FTI,)), ("codes", "i8", (MAX_FTI,)),   # last schedule
    ("pwm_duty", "f8", (4,)),                           # its limited duty
    # scratch of the PWM generator (no allocation per tick)
    ("rows", "i8", (MAX_FTI, 4)), ("ev_t", "i8", (MAX_EVENTS,)), ("ev_i", "i8", (MAX_EVENTS,)),
    ("ev_s", "i8", (MAX_EVENTS,)), ("st", "i8", (4,)), ("e", "f8", (4,)),
], align=True)


def make_params(params: RobotParams, *, speed_anti_windup: bool = True) -> np.ndarray:
    """The :data:`PARAMS` record (shape (1,)) of a robot (SI values of scara_common.params).
    ``speed_anti_windup=False``: a naive speed-loop integrator (to show what anti-windup buys)."""
    d, g = params.drive, params.gains
    t2 = SPEED_TICKS * TICK_NS * 1e-9
    t3 = CURRENT_TICKS * TICK_NS * 1e-9
    rec = np.zeros(1, PARAMS)
    p = rec[0]
    p["speed_ticks"] = SPEED_TICKS
    p["dcv"] = d.bus_voltage_V
    p["adc_half"] = 1 << (d.current_adc_bits - 1)
    p["adc_fs"] = d.current_adc_full_scale_A
    p["ad_half"] = 1 << (d.speed_ad_bits - 1)
    p["ad_fs"] = d.speed_command_vmax_V
    p["w_max"] = [m.max_speed_rad_s for m in params.motors]
    p["speed_per_count"] = [2.0 * math.pi / (m.counts_per_rev * t2) for m in params.motors]
    for name, kp, ki, umax, period in (("sp", g.speed_kp, g.speed_ki, d.current_limit_A, t2),
                                       ("cu", g.current_kp, g.current_ki, d.bus_voltage_V, t3)):
        p[name + "_kp"] = np.broadcast_to(np.asarray(kp, float), (4,))
        p[name + "_kit"] = [float(k) * period for k in np.broadcast_to(np.asarray(ki, float), (4,))]
        p[name + "_umax"] = np.broadcast_to(np.asarray(umax, float), (4,))
    pr = params.protection
    p["protect"] = pr is not None
    if pr is not None:
        p["overcurrent_A"] = pr.overcurrent_A
        p["i2t_k"] = [t3 / tau for tau in pr.thermal_time_constant_s]
    p["i2t_trip"] = [m.rated_current_A * m.rated_current_A for m in params.motors]
    p["pwm"] = pwm_params(params)[0]
    p["sp_aw"] = bool(speed_anti_windup)
    for name in ("sp_kp", "sp_kit", "cu_kp", "cu_kit"):
        if not (np.isfinite(p[name]).all() and (p[name] >= 0).all()):
            raise ValueError(f"servo gains: {name} must be finite and >= 0, got {p[name]}")
    if not (p["sp_umax"] > 0).all() or not p["cu_umax"].min() > 0:
        raise ValueError("servo limits (current_limit_A, bus voltage) must be positive")
    return rec


def new_state(start_counts: tuple[int, ...] | None = None) -> np.ndarray:
    """The :data:`STATE` record (shape (1,)) before the first tick. ``start_counts``: the counts of the
    first speed window's start (default: those of the first tick stepped)."""
    rec = np.zeros(1, STATE)
    s = rec[0]
    s["last_tick"] = -1
    if start_counts is not None:
        s["have_prev"] = 1
        s["prev_counts"] = start_counts
    return rec


@numba.njit(cache=True)
def _off(s):  # pragma: no cover - compiled
    """Loops stopped: integrators and saturation cleared, I_d = V_d = duty = 0."""
    for i in range(4):
        s.sp_x[i] = 0.0
        s.sp_sat[i] = 0
        s.cu_x[i] = 0.0
        s.cu_sat[i] = 0
        s.i_d[i] = 0.0
        s.v_d[i] = 0.0
        s.duty[i] = 0.0


@numba.njit(cache=True)
def _protect(p, s, tick):  # pragma: no cover - compiled
    """I^2t update and overcurrent / I^2t trips on the sensed currents of this tick."""
    if p.protect == 0:
        return False
    over = False
    for i in range(4):
        ii = s.i_meas[i]
        s.i2t[i] += (ii * ii - s.i2t[i]) * p.i2t_k[i]
        if s.tripped != 0:
            continue
        if abs(ii) > p.overcurrent_A[i]:
            s.trip_kind[i] = 1
            s.trip_value[i] = ii
            over = True
        elif s.i2t[i] > p.i2t_trip[i]:
            s.trip_kind[i] = 2
            s.trip_value[i] = s.i2t[i]
            over = True
    if over:
        s.tripped = 1
        s.trip_tick = tick
        _off(s)
    return over


@numba.njit(cache=True)
def _measure_speed(p, s, counts):  # pragma: no cover - compiled
    for i in range(4):
        s.w_meas[i] = (counts[i] - s.prev_counts[i]) * p.speed_per_count[i]
        s.prev_counts[i] = counts[i]


@numba.njit(cache=True)
def step(pa, sa, tick, counts, current_codes, have_command, volts, enabled):  # pragma: no cover - compiled
    """One 0.2 ms tick of the driver (module docstring) on records ``pa`` (PARAMS) and ``sa`` (STATE).

    ``counts``/``current_codes`` (4,) int64: Sensors(k). ``have_command``: a speed command is given
    (``volts`` (4,) V, ``enabled`` its drive enable), else the held one is used. Leaves the schedule
    of [t_k, t_k+1) in the state (``nfti``, ``starts``, ``codes``, ``pwm_duty``). Returns OK,
    TRIPPED (a protection tripped now) or -1 - i (axis i's loop error is not finite).
    """
    p = pa[0]
    s = sa[0]
    if have_command != 0:
        if enabled == 0 and s.tripped == 0 and s.disabled == 0:
            s.disabled = 1
            s.disabled_tick = tick
            _off(s)
        for i in range(4):
            s.volts[i] = volts[i]
        s.have_command = 1
    if s.have_prev == 0:
        for i in range(4):
            s.prev_counts[i] = counts[i]
        s.have_prev = 1
    for i in range(4):
        s.i_meas[i] = current_codes[i] * p.adc_fs[i] / p.adc_half
    result = TRIPPED if _protect(p, s, tick) else OK
    s.last_tick = tick
    if s.tripped != 0 or s.disabled != 0:   # safe state: bridges off, speed still measured
        if tick % p.speed_ticks == 0:
            _measure_speed(p, s, counts)
        s.nfti = 1
        s.starts[0] = 0
        s.codes[0] = OFF_CODE
        for i in range(4):
            s.pwm_duty[i] = 0.0
        return result
    e = s.e
    if tick % p.speed_ticks == 0:
        for i in range(4):
            c = clamp_code(rha(s.volts[i] / p.ad_fs * p.ad_half), p.ad_half)
            s.ad_codes[i] = c
            s.w_cmd[i] = c / p.ad_half * p.w_max[i]
        _measure_speed(p, s, counts)
        for i in range(4):
            e[i] = s.w_cmd[i] - s.w_meas[i]
        bad = pi_step(e, s.sp_x, s.sp_sat, p.sp_kp, p.sp_kit, p.sp_umax, p.sp_aw != 0, s.i_d)
        if bad >= 0:
            return -1 - bad
    for i in range(4):
        e[i] = s.i_d[i] - s.i_meas[i]
    bad = pi_step(e, s.cu_x, s.cu_sat, p.cu_kp, p.cu_kit, p.cu_umax, True, s.v_d)
    if bad >= 0:
        return -1 - bad
    for i in range(4):
        s.duty[i] = s.v_d[i] / p.dcv
    s.nfti = _pwm(p.pwm, s)
    return result


@numba.njit(cache=True)
def _pwm(pw, s):  # pragma: no cover - compiled
    """scara_servo.pwm.pwm_schedule on the state's own arrays (duties are finite here)."""
    m = pw.duty_max
    ne = 0
    for i in range(4):
        x = s.duty[i]
        x = m if x > m else -m if x < -m else x
        s.pwm_duty[i] = x
        ne = motor_edges(x, pw, i, s.ev_t, s.ev_i, s.ev_s, ne, pw.tick_ns)
    nf = merge_edges(s.ev_t, s.ev_i, s.ev_s, ne, 4, s.starts, s.rows, s.st)
    for j in range(nf):
        s.codes[j] = 27 * (s.rows[j, 0] + 1) + 9 * (s.rows[j, 1] + 1) + 3 * (s.rows[j, 2] + 1) + (s.rows[j, 3] + 1)
    return nf


# --------------------------------------------------------------------------- reading the state


def _fmt(values: object) -> str:
    return ", ".join(f"{v:.6g}" for v in np.asarray(values, float).tolist())


def trip_faults(params: RobotParams, pa: np.ndarray, sa: np.ndarray) -> list[Fault]:
    """The Fault records of the trip the kernel latched in ``sa`` (one per axis over its limit, in
    axis order); [] if the kernel did not trip (an external trip keeps its own Fault)."""
    s = sa[0]
    if not s["tripped"] or s["external_trip"]:
        return []
    p = pa[0]
    tick = int(s["trip_tick"])
    out = []
    pr = params.protection
    for i in range(4):
        kind, v = int(s["trip_kind"][i]), float(s["trip_value"][i])
        if kind == KIND_OVERCURRENT:
            out.append(Fault(tick, "servo", AXES[i], "overcurrent",
                             (("current_A", _fmt([v])), ("limit_A", _fmt([p["overcurrent_A"][i]])))))
        elif kind == KIND_I2T:
            out.append(Fault(tick, "servo", AXES[i], "i2t",
                             (("equivalent_current_A", _fmt([math.sqrt(v)])),
                              ("rated_current_A", _fmt([params.motors[i].rated_current_A])),
                              ("thermal_time_constant_s", _fmt([pr.thermal_time_constant_s[i]])))))
    return out


def status(pa: np.ndarray, sa: np.ndarray) -> dict[str, str]:
    """The driver's /diagnostics values of a state (without the fault keys, see KernelFaults)."""
    p, s = pa[0], sa[0]
    last = int(s["last_tick"])
    return {
        "tick": str(last),
        "speed_command_received": "true" if s["have_command"] else "false",
        "speed_command_ad_code": ", ".join(str(c) for c in s["ad_codes"].tolist()),
        "speed_command_rad_s": _fmt(s["w_cmd"]),
        "speed_rad_s": _fmt(s["w_meas"]),
        "current_command_A": _fmt(s["i_d"]),
        "current_A": _fmt(s["i_meas"]),
        "voltage_command_V": _fmt(s["v_d"]),
        "duty": _fmt(s["duty"]),
        "current_limited_axes": ",".join(a for a, f in zip(AXES, s["sp_sat"].tolist(), strict=True) if f) or "none",
        "voltage_limited_axes": ",".join(a for a, f in zip(AXES, s["cu_sat"].tolist(), strict=True) if f) or "none",
        "fine_time_intervals": str(int(s["nfti"])),
        "i2t_load": _fmt(s["i2t"] / p["i2t_trip"]),
    }
