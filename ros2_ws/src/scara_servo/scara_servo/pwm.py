"""PWM generator of the servo driver (Section III.3, Fig. 4) and the FTI merge (Section IV, Fig. 5).

Law (docs/architecture.md, "PWM"), per 0.2 ms current period and motor i with duty d:

- two carrier cycles of Tc = 100 us; in cycle c the pulse is centred on c Tc + Tc/2;
- |d| is limited to d_max = 1 - 2 t_storage / Tc; the commanded half-width
  h = round_half_away(|d| Tc / 2 / t_res) timer steps (t_res = 50 ns), so
  on_cmd = c Tc + Tc/2 - h t_res, off_cmd = c Tc + Tc/2 + h t_res (centred, on the grid);
- applied pulse [on_cmd + t_dead, off_cmd + t_storage]; dropped when its width <= 0
  (2 h t_res <= t_dead - t_storage) and when d == 0;
- state during a pulse: sign(d) (+1 = +DCV via A, B-bar; -1 = -DCV via B, A-bar), else 0
  (freewheel through the low side, 0 V): the intervals T1 off, T2 on, T3 off, T4 on, T5 off.

The union of the four motors' edges gives at most 4n + 1 = 17 fine time intervals.

The law is written once, as numba kernels over the record :data:`PWM_PARAMS`:
:func:`motor_edges` (one motor's switching instants), :func:`merge_edges` (Fig. 5: stable time
sort, one interval per change of any motor's state) and :func:`pwm_schedule` (both, for the four
motors). The servo kernel calls them; :class:`PwmGenerator` and :func:`merge_fti` are their
Python faces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from scara_common.converters import rha
from scara_common.params import N_AXES, RobotParams
from scara_common.records import BRIDGE_ROWS, PwmSchedule
from scara_common.timebase import TICK_NS

__all__ = ["PwmGenerator", "PwmSchedule", "merge_fti", "PWM_PARAMS", "pwm_params", "pwm_schedule", "MAX_EVENTS",
           "MAX_FTI"]

MAX_FTI = 4 * N_AXES + 1            # 17 fine time intervals (Fig. 5)
MAX_EVENTS = 4 * N_AXES             # two pulses of two edges per motor and period

#: PWM generator constants (ns unless noted)
PWM_PARAMS = np.dtype([
    ("tick_ns", "i8"),              # current period
    ("res_ns", "i8"),               # timer resolution t_res
    ("dead_ns", "i8"),              # turn-on delay t_dead
    ("storage_ns", "i8"),           # turn-off delay t_storage
    ("h_max", "i8"),                # largest half-width (timer steps) that ends inside its cycle
    ("centres", "i8", (2,)),        # pulse centres c Tc + Tc/2 of the two carrier cycles
    ("duty_max", "f8"),             # 1 - 2 t_storage / Tc
    ("h_scale", "f8"),              # |d| -> half-width in timer steps: Tc / (2 t_res)
], align=True)


def pwm_params(params: RobotParams) -> np.ndarray:
    """The :data:`PWM_PARAMS` record (shape (1,)) of a robot's drive; raises ValueError if the carrier
    does not fit the current period (two whole cycles, edges on the timer grid)."""
    d = params.drive
    carrier, cycles, res = d.pwm_carrier_period_ns, d.pwm_pulses_per_period, d.pwm_timer_resolution_ns
    if cycles * carrier != TICK_NS:
        raise ValueError("the current period must hold a whole number of carrier cycles")
    if cycles != 2:
        raise ValueError("the PWM generator has two carrier cycles per current period (17 fine intervals)")
    half = carrier // 2
    if (half - d.storage_time_ns) % res or half % res:
        raise ValueError("half carrier and storage time must be whole timer steps")
    rec = np.zeros(1, PWM_PARAMS)
    p = rec[0]
    p["tick_ns"], p["res_ns"], p["dead_ns"], p["storage_ns"] = TICK_NS, res, d.dead_time_ns, d.storage_time_ns
    p["h_max"] = (half - d.storage_time_ns) // res
    p["centres"] = [c * carrier + half for c in range(cycles)]
    p["duty_max"] = 1.0 - 2.0 * d.storage_time_ns / carrier
    p["h_scale"] = carrier / (2.0 * res)
    return rec


# --------------------------------------------------------------------------- the law (compiled)


@numba.njit(cache=True)
def motor_edges(x, p, motor, ev_t, ev_i, ev_s, ne, t_end):  # pragma: no cover - compiled
    """Append motor ``motor``'s switching instants (t_ns, motor, state) for the limited duty ``x``
    to the event arrays from index ``ne``; edges at or after ``t_end`` (ns) are dropped. Returns the
    new event count. Order: per carrier cycle, the on edge, then the off edge."""
    if x == 0.0:
        return ne
    sgn = 1 if x > 0 else -1
    h = rha((-x if x < 0 else x) * p.h_scale)
    if h > p.h_max:
        h = p.h_max
    w = h * p.res_ns
    on_d = p.dead_ns - w
    off_d = p.storage_ns + w
    if off_d <= on_d:
        return ne
    for c in range(2):
        t = p.centres[c]
        if t + on_d < t_end:
            ev_t[ne] = t + on_d
            ev_i[ne] = motor
            ev_s[ne] = sgn
            ne += 1
        if t + off_d < t_end:
            ev_t[ne] = t + off_d
            ev_i[ne] = motor
            ev_s[ne] = 0
            ne += 1
    return ne


@numba.njit(cache=True)
def merge_edges(ev_t, ev_i, ev_s, ne, n_motors, starts, rows, st):  # pragma: no cover - compiled
    """Fine time intervals (Fig. 5) of ``ne`` events (any order) of ``n_motors`` motors, all in state 0
    at t = 0: a stable sort by time (a motor's own edges at one instant keep their order), then one
    interval per instant at which some motor's state changes (``starts``, ``rows``); intervals of zero
    length and boundaries where no state changes are dropped. ``st`` (n_motors,) scratch. Returns the
    number of intervals."""
    for a in range(1, ne):   # stable insertion sort by time
        t, ii, ss = ev_t[a], ev_i[a], ev_s[a]
        b = a - 1
        while b >= 0 and ev_t[b] > t:
            ev_t[b + 1], ev_i[b + 1], ev_s[b + 1] = ev_t[b], ev_i[b], ev_s[b]
            b -= 1
        ev_t[b + 1], ev_i[b + 1], ev_s[b + 1] = t, ii, ss
    for q in range(n_motors):
        st[q] = 0
    nf = 0
    cur = 0
    for e in range(ne + 1):
        if e < ne and ev_t[e] == cur:
            st[ev_i[e]] = ev_s[e]
            continue
        same = nf > 0
        if same:
            for q in range(n_motors):
                if rows[nf - 1, q] != st[q]:
                    same = False
                    break
        if not same:
            starts[nf] = cur
            for q in range(n_motors):
                rows[nf, q] = st[q]
            nf += 1
        if e < ne:
            cur = ev_t[e]
            st[ev_i[e]] = ev_s[e]
    return nf


@numba.njit(cache=True)
def pwm_schedule(duty_in, p, duty_out, starts, rows, codes, ev_t, ev_i, ev_s, st):  # pragma: no cover - compiled
    """The switching command of one period for the four motors' duties ``duty_in``.

    Out: ``duty_out`` (4,) limited duties, ``starts``/``rows``/``codes`` of the fine time intervals
    (row code as :func:`scara_common.records.row_code`). Scratch: ``ev_*`` (MAX_EVENTS,), ``st``
    (4,). Returns the number of intervals, or -1 - i if duty i is not finite.
    """
    m = p.duty_max
    for i in range(4):
        x = duty_in[i]
        if not math.isfinite(x):
            return -1 - i
        duty_out[i] = m if x > m else -m if x < -m else x
    ne = 0
    for i in range(4):
        ne = motor_edges(duty_out[i], p, i, ev_t, ev_i, ev_s, ne, p.tick_ns)
    nf = merge_edges(ev_t, ev_i, ev_s, ne, 4, starts, rows, st)
    for j in range(nf):
        codes[j] = 27 * (rows[j, 0] + 1) + 9 * (rows[j, 1] + 1) + 3 * (rows[j, 2] + 1) + (rows[j, 3] + 1)
    return nf


# --------------------------------------------------------------------------- Python faces


class PwmScratch:
    """Output and scratch arrays of one :func:`pwm_schedule` call."""

    def __init__(self) -> None:
        self.duty = np.zeros(N_AXES)
        self.starts = np.zeros(MAX_FTI, np.int64)
        self.rows = np.zeros((MAX_FTI, N_AXES), np.int64)
        self.codes = np.zeros(MAX_FTI, np.int64)
        self.ev_t = np.zeros(MAX_EVENTS, np.int64)
        self.ev_i = np.zeros(MAX_EVENTS, np.int64)
        self.ev_s = np.zeros(MAX_EVENTS, np.int64)
        self.st = np.zeros(N_AXES, np.int64)


def schedule_record(tick: int, nf: int, starts: np.ndarray, codes: np.ndarray, duty: np.ndarray) -> PwmSchedule:
    """The PwmSchedule of a kernel's output (rows as the canonical :data:`BRIDGE_ROWS` tuples)."""
    c = tuple(codes[:nf].tolist())
    return PwmSchedule(tick, tuple(starts[:nf].tolist()), tuple(BRIDGE_ROWS[j] for j in c),  # type: ignore[arg-type]
                       tuple(duty.tolist()), c)  # type: ignore[arg-type]


def merge_fti(
    edges_per_motor: Sequence[Sequence[tuple[int, int]]], tick_ns: int
) -> tuple[tuple[int, ...], tuple[tuple[int, ...], ...]]:
    """Fine time intervals of one period from each motor's edges (Fig. 5), by :func:`merge_edges`.

    ``edges_per_motor[i]``: motor i's switching instants ``(t_ns, state)`` in time order,
    0 <= t_ns <= tick_ns; every motor is in state 0 at t = 0 unless an edge at 0 says
    otherwise; edges at ``tick_ns`` fall outside the period and are ignored.
    Returns ``(starts_ns, states)``: interval j is [starts_ns[j], starts_ns[j+1]) (the last
    ends at ``tick_ns``) with motor states ``states[j]``; starts_ns[0] == 0, strictly
    increasing; zero-length intervals and boundaries where no state changes are dropped.
    """
    events: list[tuple[int, int, int]] = []
    for i, edges in enumerate(edges_per_motor):
        prev = 0
        for t, s in edges:
            if t < prev or t > tick_ns:
                raise ValueError(f"motor {i}: edge times must be ordered within [0, {tick_ns}] ns, got {t}")
            if s not in (-1, 0, 1):
                raise ValueError(f"motor {i}: bridge state must be -1, 0 or +1, got {s!r}")
            prev = t
            if t < tick_ns:
                events.append((t, i, s))
    n, ne = len(edges_per_motor), len(events)
    ev = np.array(events, np.int64).reshape(ne, 3)
    starts = np.zeros(ne + 1, np.int64)
    rows = np.zeros((ne + 1, max(n, 1)), np.int64)
    nf = merge_edges(ev[:, 0].copy(), ev[:, 1].copy(), ev[:, 2].copy(), ne, n, starts, rows, np.zeros(max(n, 1),
                     np.int64))
    return tuple(starts[:nf].tolist()), tuple(tuple(r[:n].tolist()) for r in rows[:nf])


class PwmGenerator:
    """Carrier comparison with dead and storage time for the four motors (Python face of the kernel).

    ==================== ========================================= ======
    schedule(tick, duty) duty (4,) in [-1, 1] -> PwmSchedule        input
    carrier_ns           Tc, carrier period                         ns
    cycles               carrier cycles per current period (2)      -
    dead_ns, storage_ns  turn-on / turn-off delay of the bridge     ns
    duty_max             1 - 2 t_storage / Tc                       -
    ==================== ========================================= ======
    """

    def __init__(self, params: RobotParams) -> None:
        d = params.drive
        self.params = pwm_params(params)
        p = self.params[0]
        self.tick_ns = int(p["tick_ns"])
        self.carrier_ns = d.pwm_carrier_period_ns
        self.cycles = d.pwm_pulses_per_period
        self.res_ns = int(p["res_ns"])
        self.dead_ns = int(p["dead_ns"])
        self.storage_ns = int(p["storage_ns"])
        self.duty_max = float(p["duty_max"])
        self._w = PwmScratch()

    def limit(self, duty: float) -> float:
        """Duty clamped to [-duty_max, duty_max]."""
        m = self.duty_max
        return m if duty > m else -m if duty < -m else float(duty)

    def per_motor_edges(self, duty: float) -> list[tuple[int, int]]:
        """Switching instants ``(t_ns, state)`` of one motor in [0, tick_ns] (T1..T5 of Fig. 4)."""
        if not math.isfinite(duty):
            raise ValueError(f"duty must be finite, got {duty}")
        w = self._w
        n = motor_edges(self.limit(duty), self.params[0], 0, w.ev_t, w.ev_i, w.ev_s, 0, self.tick_ns + 1)
        return [(int(w.ev_t[j]), int(w.ev_s[j])) for j in range(n)]

    def schedule(self, tick: int, duty: Sequence[float] | np.ndarray) -> PwmSchedule:
        """Switching command of [t_tick, t_tick+1) for the four motors' duties."""
        d = np.asarray(duty, dtype=float)
        if d.shape != (N_AXES,):
            raise ValueError(f"need {N_AXES} duties, got {d.size}")
        w = self._w
        nf = pwm_schedule(d, self.params[0], w.duty, w.starts, w.rows, w.codes, w.ev_t, w.ev_i, w.ev_s, w.st)
        if nf < 0:
            raise ValueError(f"duty must be finite, got {d[-1 - nf]}")
        return schedule_record(tick, nf, w.starts, w.codes, w.duty)
