"""The axis controller's step, once: a compiled function over its parameter and state records.

Section III.2. At ticks k with k % 8 == 0 (T1 = 1.6 ms); setpoint S_n arrives at k = 80 n and
is the encoder count of the plan at the END of its 16 ms period (docs/architecture.md, step 3):

    r_k   = S_{n-1} + round_half_away((j + 1) (S_n - S_{n-1}) / 10),  j = (k % 80) / 8 in 0..9
    e_k   = r_k - counts(k)                                   [counts]
    w_d   = Kp e + Ki int e dt,  e = e_k * 2 pi / CPR [rad motor]   (Eq. 17, scara_common.pi,
            limited to +-w_max so the integrator cannot wind up behind the D/A limit)
    code  = clamp(round_half_away(w_d / w_max * 2^(bits-1)), -2^(bits-1), 2^(bits-1) - 1)
    volts = code * Vmax / 2^(bits-1)

Following-error protection: |e_k| above the limit on ``following_error_samples`` consecutive
samples trips the controller (latched): from that sample on code 0 (0 V) and drive enable off.

:func:`step` is the kernel the Python class (:class:`scara_axis.controller.AxisController`), the
node and the compiled engine run; :func:`status` and :func:`trip_faults` read a state record.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scara_common.converters import clamp_code, rha, rha_div
from scara_common.faults import Fault
from scara_common.params import AXES, RobotParams
from scara_common.pi import pi_step
from scara_common.timebase import MAIN_TICKS, POSITION_TICKS, TICK_NS

__all__ = ["PARAMS", "STATE", "make_params", "new_state", "step", "status", "trip_faults", "OK", "TRIPPED"]

OK, TRIPPED = 0, 1

PARAMS = np.dtype([
    ("period", "i8"), ("main_ticks", "i8"), ("points", "i8"),   # sample and setpoint periods (ticks), points (10)
    ("rad_per_count", "f8", (4,)),               # 2 pi / CPR (rad motor per count)
    ("kp", "f8", (4,)), ("kit", "f8", (4,)), ("w_max", "f8", (4,)),   # PI (rad/s per rad, Ki T; limit rad/s)
    ("da_half", "i8"), ("vmax", "f8"),           # D/A 2^(bits-1); +-Vmax (V)
    ("fe_enabled", "i8"), ("fe_limit", "i8", (4,)), ("fe_samples", "i8"),   # following-error protection
], align=True)

STATE = np.dtype([
    ("last_tick", "i8"),
    ("have_prev", "i8"), ("prev_sp", "i8", (4,)),   # S_{n-1}
    ("have_sp", "i8"), ("sp", "i8", (4,)), ("sp_tick", "i8"),   # S_n and its tick
    ("ref", "i8", (4,)), ("err", "i8", (4,)),       # r_k, e_k (counts)
    ("w_d", "f8", (4,)),                            # speed demand (rad/s motor)
    ("x", "f8", (4,)), ("sat", "i8", (4,)),         # PI integrator, saturation
    ("da", "i8", (4,)), ("volts", "f8", (4,)), ("enabled", "i8"), ("have_cmd", "i8"),   # the command
    ("over", "i8", (4,)),                           # consecutive samples above the limit
    ("tripped", "i8"), ("trip_tick", "i8"), ("trip_axes", "i8", (4,)), ("trip_err", "i8", (4,)),
    ("e", "f8", (4,)),                              # scratch
], align=True)


def make_params(params: RobotParams) -> np.ndarray:
    """The :data:`PARAMS` record (shape (1,)) of a robot."""
    g, d = params.gains, params.drive
    t1 = POSITION_TICKS * TICK_NS * 1e-9
    rec = np.zeros(1, PARAMS)
    p = rec[0]
    p["period"] = POSITION_TICKS
    p["main_ticks"] = MAIN_TICKS
    p["points"] = MAIN_TICKS // POSITION_TICKS
    p["rad_per_count"] = [2.0 * math.pi / m.counts_per_rev for m in params.motors]
    p["kp"] = np.broadcast_to(np.asarray(g.position_kp, float), (4,))
    p["kit"] = [float(k) * t1 for k in np.broadcast_to(np.asarray(g.position_ki, float), (4,))]
    p["w_max"] = [m.max_speed_rad_s for m in params.motors]
    p["da_half"] = 1 << (d.da_bits - 1)
    p["vmax"] = d.speed_command_vmax_V
    pr = params.protection
    p["fe_enabled"] = pr is not None
    p["fe_samples"] = 1 if pr is None else pr.following_error_samples
    if pr is not None:
        p["fe_limit"] = pr.following_error_limit_counts
    for name in ("kp", "kit"):
        if not (np.isfinite(p[name]).all() and (p[name] >= 0).all()):
            raise ValueError(f"position gains: {name} must be finite and >= 0, got {p[name]}")
    return rec


def new_state(start_counts: tuple[int, ...] | None = None) -> np.ndarray:
    """The :data:`STATE` record (shape (1,)) before the first sample; ``start_counts``: S_{-1}."""
    rec = np.zeros(1, STATE)
    s = rec[0]
    s["last_tick"] = -1
    s["sp_tick"] = -1
    s["enabled"] = 1
    if start_counts is not None:
        s["have_prev"] = 1
        s["prev_sp"] = start_counts
    return rec


@numba.njit(cache=True)
def step(pa, sa, tick, counts, have_setpoint, setpoint):  # pragma: no cover - compiled
    """One 1.6 ms sample at ``tick`` (tick % 8 == 0) on records ``pa`` (PARAMS) and ``sa`` (STATE).

    ``counts`` (4,) int64: the encoder counts of tick k. ``have_setpoint`` and ``setpoint`` (4,)
    int64: S_n, required (and only read) when tick % 80 == 0. Leaves the command in the state
    (``da``, ``volts``, ``enabled``). Returns OK, TRIPPED (the protection tripped now) or -1 - i
    (axis i's error is not finite).
    """
    p = pa[0]
    s = sa[0]
    if tick % p.main_ticks == 0 and have_setpoint != 0:
        if s.have_prev == 0:            # first setpoint, no start counts: start where the robot is
            for i in range(4):
                s.prev_sp[i] = counts[i]
            s.have_prev = 1
        elif s.have_sp != 0:
            for i in range(4):
                s.prev_sp[i] = s.sp[i]
        for i in range(4):
            s.sp[i] = setpoint[i]
        s.have_sp = 1
        s.sp_tick = tick
    j = (tick % p.main_ticks) // p.period
    for i in range(4):
        a = s.prev_sp[i]
        s.ref[i] = a + rha_div((j + 1) * (s.sp[i] - a), p.points)
        s.err[i] = s.ref[i] - counts[i]
    result = OK
    if p.fe_enabled != 0 and s.tripped == 0:
        over = False
        for i in range(4):
            s.over[i] = s.over[i] + 1 if abs(s.err[i]) > p.fe_limit[i] else 0
            if s.over[i] >= p.fe_samples:
                s.trip_axes[i] = 1
                s.trip_err[i] = s.err[i]
                over = True
        if over:
            s.tripped = 1
            s.trip_tick = tick
            result = TRIPPED
    s.last_tick = tick
    s.have_cmd = 1
    if s.tripped != 0:                  # safe state: zero speed command, drive enable off
        for i in range(4):
            s.w_d[i] = 0.0
            s.da[i] = 0
            s.volts[i] = 0 * p.vmax / p.da_half
        s.enabled = 0
        return result
    e = s.e
    for i in range(4):
        e[i] = s.err[i] * p.rad_per_count[i]
    bad = pi_step(e, s.x, s.sat, p.kp, p.kit, p.w_max, True, s.w_d)
    if bad >= 0:
        return -1 - bad
    for i in range(4):
        c = clamp_code(rha(s.w_d[i] / p.w_max[i] * p.da_half), p.da_half)
        s.da[i] = c
        s.volts[i] = c * p.vmax / p.da_half
    s.enabled = 1
    return result


# --------------------------------------------------------------------------- reading the state


def trip_faults(pa: np.ndarray, sa: np.ndarray) -> list[Fault]:
    """The Fault records of the latched following-error trip (one per axis over its limit)."""
    s = sa[0]
    if not s["tripped"]:
        return []
    lim = pa[0]["fe_limit"].tolist()
    return [Fault(int(s["trip_tick"]), "axis", AXES[i], "following_error",
                  (("following_error_counts", str(int(s["trip_err"][i]))), ("limit_counts", str(lim[i]))))
            for i in range(4) if s["trip_axes"][i]]


def status(pa: np.ndarray, sa: np.ndarray) -> dict[str, str]:
    """The controller's /diagnostics values of a state (without the fault keys)."""
    p, s = pa[0], sa[0]
    have = bool(s["have_cmd"])
    codes = s["da"].tolist() if have else [0] * 4
    half = int(p["da_half"])
    sat = [AXES[i] for i, c in enumerate(codes) if have and (c <= -half or c >= half - 1)]
    return {
        "tick": str(int(s["last_tick"])),
        "setpoint_tick": str(int(s["sp_tick"])),
        "setpoint_counts": ", ".join(str(x) for x in s["sp"].tolist()) if s["have_sp"] else "none",
        "reference_counts": ", ".join(str(x) for x in s["ref"].tolist()),
        "following_error_counts": ", ".join(str(x) for x in s["err"].tolist()),
        "speed_demand_rad_s": ", ".join(f"{w:.6g}" for w in s["w_d"].tolist()),
        "da_code": ", ".join(str(x) for x in codes),
        "da_saturated_axes": ",".join(sat) or "none",
    }
