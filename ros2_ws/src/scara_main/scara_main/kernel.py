"""The main controller's step, once: a compiled function over its parameter, table and state records.

Section III.1, play back mode. The plan (third-order profile, Eq. 16; IK of Eqs. 2-5 on LIN/CIRC;
:mod:`scara_main.planner`) has no feedback, so it is sampled once, ahead, into a
:class:`SetpointTable`: row n holds, for the 16 ms period starting at tick 80 n, the setpoint S_n =
joint_to_counts(theta_d(t_{k+80})) (nearest), theta_d(t_{k+80}) itself, theta_d and its rate at
t_k, and the payload of t_k. The step of tick k = 80 n:

1. measured soft limits: the joint position of the encoder counts of tick k - 80 (the block's
   delayed input) must lie in Table 1's range widened by ``protection.soft_limit_margin``;
2. commanded soft limits: theta_d(t_{k+80}) must too;
3. a violation trips (latched): from then on the controller holds its last setpoint (stop);
4. out: S_n (counts), the payload, theta_d(t_k) and its rate (q_des, qd_des; 0 rate when held).

:func:`soft_limit_violation` is the one test of a joint vector against the limits (the kernel and
scara_common.faults.check_soft_limits both run it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scara_common.converters import round_half_away_array
from scara_common.faults import Fault, format_joint, soft_limit_violation, soft_limits
from scara_common.kinematics import TWO_PI, counts_per_rev, gear_ratios
from scara_common.params import AXES, RobotParams
from scara_common.timebase import MAIN_TICKS, TICK_NS

__all__ = ["PARAMS", "STATE", "SetpointTable", "make_params", "new_state", "setpoint_table", "step", "trip_faults",
           "OK", "TRIPPED", "WHAT"]

OK, TRIPPED = 0, 1
#: what a soft-limit trip saw: the commanded (0) or the measured (1) position
WHAT = ("commanded", "measured")

PARAMS = np.dtype([
    ("period", "i8"),                     # ticks per setpoint (80)
    ("protect", "i8"),                    # 1: the soft limits are armed
    ("lo", "f8", (4,)), ("hi", "f8", (4,)),   # soft limits (rad; Z m)
    ("cpr", "f8", (4,)),                  # encoder counts per motor revolution
    ("n", "f8", (4,)),                    # gear ratios
    ("start_counts", "i8", (4,)),         # S_-1 (the plan's start, nearest)
    ("q_start", "f8", (4,)),              # the plan's start (rad; Z m)
], align=True)

STATE = np.dtype([
    ("last_tick", "i8"),                  # -1: none
    ("held", "i8"),                       # table row of the setpoint held (-1: the start position)
    ("tripped", "i8"), ("disabled", "i8"), ("external", "i8"),   # external: tripped from outside
    ("trip_tick", "i8"), ("trip_axis", "i8"), ("trip_what", "i8"),
    ("trip_value", "f8"), ("trip_limit", "f8"),
    ("q", "f8", (4,)),                    # scratch: the measured joint position
], align=True)


@dataclass(frozen=True)
class SetpointTable:
    """The plan sampled for the main controller, row n for the period at tick 80 n (N rows).

    ``counts`` int64 (N, 4) S_n; ``q_next`` (N, 4) theta_d(t_{k+80}); ``q_des``, ``qd_des`` (N, 4)
    theta_d(t_k) and its rate (rad, rad, m, rad; /s); ``payload_kg`` (N,) kg.
    """

    counts: np.ndarray
    q_next: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    payload_kg: np.ndarray

    @property
    def rows(self) -> int:
        return int(self.counts.shape[0])


def setpoint_table(params: RobotParams, plan: object, n_rows: int) -> SetpointTable:
    """Sample ``plan`` (scara_main.planner.Plan) at ticks 0, 80, ..., 80 n_rows: rows 0..n_rows-1.

    Element-wise numpy on every instant at once; counts as scara_common.kinematics.joint_to_counts
    (round half away). A non-finite theta_d(t_{k+80}) gets counts 0: the commanded soft-limit check
    trips before such a row is ever used.
    """
    ticks = np.arange(n_rows + 1, dtype=np.int64) * MAIN_TICKS
    t = ticks * TICK_NS * 1e-9
    q, qd, _ = plan.sample(t)    # type: ignore[attr-defined]
    q_next = np.ascontiguousarray(q[1:])
    c = gear_ratios(params) * q_next * counts_per_rev(params) / TWO_PI
    finite = np.isfinite(c).all(axis=1)
    counts = np.zeros((n_rows, 4), np.int64)
    counts[finite] = round_half_away_array(c[finite]).astype(np.int64)
    payload = np.array([plan.payload_at(float(x)) for x in t[:-1]])   # type: ignore[attr-defined]
    return SetpointTable(counts, q_next, np.ascontiguousarray(q[:-1]), np.ascontiguousarray(qd[:-1]), payload)


def make_params(params: RobotParams, start_counts: tuple[int, ...], q_start: np.ndarray) -> np.ndarray:
    """The :data:`PARAMS` record (shape (1,))."""
    rec = np.zeros(1, PARAMS)
    p = rec[0]
    p["period"] = MAIN_TICKS
    p["protect"] = params.protection is not None
    if params.protection is not None:
        lim = np.array(soft_limits(params))
        p["lo"], p["hi"] = lim[:, 0], lim[:, 1]
    p["cpr"] = counts_per_rev(params)
    p["n"] = gear_ratios(params)
    p["start_counts"] = start_counts
    p["q_start"] = q_start
    return rec


def new_state() -> np.ndarray:
    """The :data:`STATE` record (shape (1,)) before the first step."""
    rec = np.zeros(1, STATE)
    rec[0]["last_tick"] = -1
    rec[0]["held"] = -1
    return rec


_violation = numba.njit(cache=True)(soft_limit_violation)


@numba.njit(cache=True)
def _trip(s, tick, axis, what, value, limit):  # pragma: no cover - compiled
    s.tripped = 1
    s.trip_tick = tick
    s.trip_axis = axis
    s.trip_what = what
    s.trip_value = value
    s.trip_limit = limit


@numba.njit(cache=True)
def step(pa, sa, counts, q_next, q_des, qd_des, payload, tick, have_measured, measured_tick, measured,
         out_counts, out_q, out_qd):  # pragma: no cover - compiled
    """The setpoint of tick ``tick`` (k % 80 == 0) from the table arrays (rows of
    :class:`SetpointTable`), on records ``pa`` (PARAMS) and ``sa`` (STATE).

    ``have_measured``/``measured_tick``/``measured`` (4,) int64: the encoder counts of tick k - 80
    (checked against the soft limits first). Out: ``out_counts`` (4,) int64, ``out_q``/``out_qd``
    (4,); returns the payload (kg) of the period. Sets ``sa.tripped`` on a violation (latched).
    """
    p = pa[0]
    s = sa[0]
    row = tick // p.period
    s.last_tick = tick
    if p.protect != 0 and have_measured != 0 and s.tripped == 0 and s.disabled == 0:
        for i in range(4):
            s.q[i] = measured[i] * TWO_PI / p.cpr[i] / p.n[i]   # kinematics.counts_to_joint
        i, lim = _violation(s.q, p.lo, p.hi)
        if i >= 0:
            _trip(s, measured_tick, i, 1, s.q[i], lim)
    if p.protect != 0 and s.tripped == 0 and s.disabled == 0:
        i, lim = _violation(q_next[row], p.lo, p.hi)
        if i >= 0:
            _trip(s, tick, i, 0, q_next[row, i], lim)
    if s.tripped != 0 or s.disabled != 0:   # hold the last setpoint: stop
        h = s.held
        for i in range(4):
            out_counts[i] = p.start_counts[i] if h < 0 else counts[h, i]
            out_q[i] = p.q_start[i] if h < 0 else q_next[h, i]
            out_qd[i] = 0.0
        return payload[row]
    s.held = row
    for i in range(4):
        out_counts[i] = counts[row, i]
        out_q[i] = q_des[row, i]
        out_qd[i] = qd_des[row, i]
    return payload[row]


def trip_faults(params: RobotParams, sa: np.ndarray) -> list[Fault]:
    """The soft_limit Fault of the latched trip ([] if none)."""
    s = sa[0]
    if not s["tripped"] or s["external"]:
        return []
    i, what = int(s["trip_axis"]), WHAT[int(s["trip_what"])]
    return [Fault(int(s["trip_tick"]), "main", AXES[i], "soft_limit",
                  ((f"{what}_position", format_joint(params, i, float(s["trip_value"]))),
                   ("limit", format_joint(params, i, float(s["trip_limit"])))))]
