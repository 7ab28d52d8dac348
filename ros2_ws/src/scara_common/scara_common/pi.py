"""Discrete PI controller with output limit and anti-windup, four axes at once.

Used by the position loop (Eq. 17, T = 1.6 ms), the speed loop (T = 1.0 ms) and the
current loop (T = 0.2 ms) of Section III. Forward-Euler integrator, output held for one
period (Drake-style: the output of sample k is computed from e_k and the state x_k):

    u_k     = Kp e_k + x_k                          (unlimited output)
    y_k     = clamp(u_k, -u_max, +u_max)            (returned output)
    x_{k+1} = x_k                                   if |u_k| > u_max and e_k u_k > 0
            = clamp(x_k + Ki T e_k, -u_max, +u_max) otherwise

so x_k = Ki * sum_{j<k} e_j T approximates Ki int e dt, and at sample 0 x_0 = 0 (y_0 = Kp e_0).
Anti-windup is conditional integration (the integrator stops while the output is
saturated and the error pushes it further into saturation) plus a clamp of the
integrator to the output range (it can never ask for more than the limit on its own).
With ``anti_windup=False`` the integrator is naive (always integrates, no clamp): the
reference the tests compare against.

Ports and parameters (per axis, shape (4,)):

========== ============================================= ========================
e          error (loop input unit, e.g. rad, rad/s, A)    input
y          limited output (e.g. rad/s, A, V)              output
x          integrator state (output unit)                 state
Kp         proportional gain (output unit / input unit)   parameter, >= 0
Ki         integral gain (output unit / (input unit s))   parameter, >= 0
T          sampling period (s)                            parameter, > 0
u_max      output limit (output unit)                     parameter, > 0
========== ============================================= ========================

The arithmetic is plain Python floats over the four axes (about 1 us per step, ten
times faster than numpy on length-4 arrays); :meth:`step` accepts and returns numpy
arrays, :meth:`step_list` is the list fast path. Both do the same operations in the
same order, so results are bit-identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from scara_common.params import N_AXES

__all__ = ["PI"]


def _four(name: str, v: float | Sequence[float] | np.ndarray, positive: bool) -> tuple[float, ...]:
    arr = np.broadcast_to(np.asarray(v, dtype=float), (N_AXES,))
    for i, x in enumerate(arr):
        if not math.isfinite(x) or x < 0 or (positive and x == 0):
            raise ValueError(f"{name}[{i}] must be {'positive' if positive else 'non-negative'} and finite, got {x}")
    return tuple(float(x) for x in arr)


class PI:
    """Four-axis discrete PI with output limit and conditional-integration anti-windup."""

    def __init__(
        self,
        kp: float | Sequence[float] | np.ndarray,
        ki: float | Sequence[float] | np.ndarray,
        period_s: float,
        u_max: float | Sequence[float] | np.ndarray,
        *,
        anti_windup: bool = True,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period must be positive and finite, got {period_s}")
        self.kp = _four("kp", kp, False)
        self.ki = _four("ki", ki, False)
        self.u_max = _four("u_max", u_max, True)
        self.period_s = float(period_s)
        self.anti_windup = bool(anti_windup)
        self._kit = tuple(k * self.period_s for k in self.ki)   # Ki T per axis
        self._x = [0.0] * N_AXES
        self._sat = [False] * N_AXES

    def reset(self) -> None:
        """Integrator to zero, saturation flags cleared."""
        self._x = [0.0] * N_AXES
        self._sat = [False] * N_AXES

    @property
    def integrator(self) -> np.ndarray:
        """x_k (output unit), shape (4,): the state used by the next step."""
        return np.array(self._x)

    @property
    def saturated(self) -> tuple[bool, ...]:
        """Per axis: was the last output at its limit (|u_k| > u_max)?"""
        return tuple(self._sat)

    def set_integrator(self, x: Sequence[float] | np.ndarray) -> None:
        """Preload the integrator (e.g. bumpless start); clamped to the output range if anti-windup is on."""
        vals = [float(v) for v in x]
        if len(vals) != N_AXES or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"integrator preload must be {N_AXES} finite values, got {x!r}")
        if self.anti_windup:
            vals = [max(-m, min(m, v)) for v, m in zip(vals, self.u_max, strict=True)]
        self._x = vals

    def step(self, e: Sequence[float] | np.ndarray) -> np.ndarray:
        """One sample: limited output y_k for error e_k (shape (4,)); advances x."""
        return np.array(self.step_list([float(v) for v in e]))

    def step_list(self, e: Sequence[float]) -> list[float]:
        """:meth:`step` on Python floats (the per-tick fast path)."""
        x, sat, aw, isfinite = self._x, self._sat, self.anti_windup, math.isfinite
        out = []
        for i in range(N_AXES):
            ei = e[i]
            if not isfinite(ei):
                raise ValueError(f"PI error input of axis {i} is not finite: {ei}")
            u = self.kp[i] * ei + x[i]
            m = self.u_max[i]
            if u > m:
                y, s, push = m, True, ei > 0.0
            elif u < -m:
                y, s, push = -m, True, ei < 0.0
            else:
                y, s, push = u, False, False
            sat[i] = s
            if not aw:
                x[i] = x[i] + self._kit[i] * ei
            elif not push:
                xn = x[i] + self._kit[i] * ei
                x[i] = m if xn > m else -m if xn < -m else xn
            out.append(y)
        return out
