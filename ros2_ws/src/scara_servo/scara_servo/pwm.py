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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import itemgetter

import numpy as np
from scara_common.converters import round_half_away
from scara_common.msgfields import BRIDGE_ROWS
from scara_common.params import N_AXES, RobotParams
from scara_common.records import PwmSchedule

__all__ = ["PwmGenerator", "PwmSchedule", "merge_fti"]

Edge = tuple[int, int]   # (t_ns from the tick, bridge state from t on)
_BY_TIME = itemgetter(0)


def merge_fti(
    edges_per_motor: Sequence[Sequence[Edge]], tick_ns: int
) -> tuple[tuple[int, ...], tuple[tuple[int, ...], ...]]:
    """Fine time intervals of one period from each motor's edges (Fig. 5).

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
    return _sweep(events, len(edges_per_motor))


def _sweep(events: list[tuple[int, int, int]], n: int, rows: dict[tuple[int, ...], tuple[int, ...]] | None = None,
           ) -> tuple[tuple[int, ...], tuple[tuple[int, ...], ...]]:
    """Intervals of validated events ``(t, motor, state)``, all t < tick_ns, any order.

    ``rows``: map of state rows to canonical objects (scara_common.msgfields.BRIDGE_ROWS) for events
    whose states are Python ints (the generator's own), so consumers can validate by identity.
    """
    events.sort(key=_BY_TIME)   # stable: a motor's own edges at one instant keep their order
    state = [0] * n
    starts: list[int] = []
    states: list[tuple[int, ...]] = []
    cur = 0
    rows = {} if rows is None else rows
    for t, i, s in events:
        if t != cur:
            st = tuple(state)
            st = rows.get(st, st)   # the canonical row object (scara_common.msgfields.BRIDGE_ROWS)
            if not states or states[-1] != st:
                starts.append(cur)
                states.append(st)
            cur = t
        state[i] = s
    st = tuple(state)
    st = rows.get(st, st)
    if not states or states[-1] != st:
        starts.append(cur)
        states.append(st)
    return tuple(starts), tuple(states)


class PwmGenerator:
    """Carrier comparison with dead and storage time for the four motors.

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
        self.tick_ns = params.timing.tick_ns
        self.carrier_ns = d.pwm_carrier_period_ns
        self.cycles = d.pwm_pulses_per_period
        self.res_ns = d.pwm_timer_resolution_ns
        self.dead_ns = d.dead_time_ns
        self.storage_ns = d.storage_time_ns
        if self.cycles * self.carrier_ns != self.tick_ns:
            raise ValueError("the current period must hold a whole number of carrier cycles")
        half = self.carrier_ns // 2
        if (half - self.storage_ns) % self.res_ns or half % self.res_ns:
            raise ValueError("half carrier and storage time must be whole timer steps")
        self.duty_max = 1.0 - 2.0 * self.storage_ns / self.carrier_ns
        self._h_max = (half - self.storage_ns) // self.res_ns          # timer steps
        self._h_scale = self.carrier_ns / (2.0 * self.res_ns)         # |d| -> half-width steps
        self._centres = tuple(c * self.carrier_ns + half for c in range(self.cycles))

    def limit(self, duty: float) -> float:
        """Duty clamped to [-duty_max, duty_max]."""
        m = self.duty_max
        return m if duty > m else -m if duty < -m else float(duty)

    def per_motor_edges(self, duty: float) -> list[Edge]:
        """Switching instants ``(t_ns, state)`` of one motor in [0, tick_ns] (T1..T5 of Fig. 4)."""
        if not math.isfinite(duty):
            raise ValueError(f"duty must be finite, got {duty}")
        if duty == 0.0:
            return []
        s = 1 if duty > 0 else -1
        a = -duty if duty < 0 else duty
        h = round_half_away(a * self._h_scale)
        if h > self._h_max:
            h = self._h_max
        w = h * self.res_ns
        on_d, off_d = self.dead_ns - w, self.storage_ns + w
        if off_d <= on_d:
            return []
        edges: list[Edge] = []
        for c in self._centres:
            edges.append((c + on_d, s))
            edges.append((c + off_d, 0))
        return edges

    def schedule(self, tick: int, duty: Sequence[float] | np.ndarray) -> PwmSchedule:
        """Switching command of [t_tick, t_tick+1) for the four motors' duties."""
        m = self.duty_max
        d = []
        for x in duty:   # self.limit, inlined
            x = float(x)
            d.append(m if x > m else -m if x < -m else x)
        if len(d) != N_AXES:
            raise ValueError(f"need {N_AXES} duties, got {len(d)}")
        tick_ns, h_scale, h_max, res = self.tick_ns, self._h_scale, self._h_max, self.res_ns
        dead, storage, centres = self.dead_ns, self.storage_ns, self._centres
        events: list[tuple[int, int, int]] = []
        append = events.append
        for i in range(N_AXES):   # self.per_motor_edges(d[i]) filtered to t < tick_ns, inlined
            x = d[i]
            if not math.isfinite(x):
                raise ValueError(f"duty must be finite, got {x}")
            if x == 0.0:
                continue
            sgn = 1 if x > 0 else -1
            h = round_half_away((-x if x < 0 else x) * h_scale)
            if h > h_max:
                h = h_max
            w = h * res
            on_d, off_d = dead - w, storage + w
            if off_d <= on_d:
                continue
            for c in centres:
                if c + on_d < tick_ns:
                    append((c + on_d, i, sgn))
                if c + off_d < tick_ns:
                    append((c + off_d, i, 0))
        starts, states = _sweep(events, N_AXES, BRIDGE_ROWS)
        return PwmSchedule(tick=tick, starts_ns=starts, states=states, duty=tuple(d))  # type: ignore[arg-type]
