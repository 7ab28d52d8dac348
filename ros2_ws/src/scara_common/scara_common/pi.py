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

The law is :func:`pi_law` (plain arithmetic over arrays of four); the block kernels call it
compiled (:data:`pi_step`), and so does :class:`PI`, the stand-alone controller of the tests and
tuning tools.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from scara_common.params import N_AXES

__all__ = ["PI", "pi_law", "pi_step"]


def _four(name: str, v: float | Sequence[float] | np.ndarray, positive: bool) -> tuple[float, ...]:
    arr = np.broadcast_to(np.asarray(v, dtype=float), (N_AXES,))
    for i, x in enumerate(arr):
        if not math.isfinite(x) or x < 0 or (positive and x == 0):
            raise ValueError(f"{name}[{i}] must be {'positive' if positive else 'non-negative'} and finite, got {x}")
    return tuple(float(x) for x in arr)


def pi_law(e, x, sat, kp, kit, umax, anti_windup, y):  # noqa: ANN001, ANN201 - compiled as pi_step
    """One sample of the four-axis PI (module docstring): ``y`` = limited output for error ``e``.

    In place: ``x`` (integrator, output unit), ``sat`` (1 where the output was limited), ``y``.
    ``kit`` = Ki T per axis. Returns the index of the first non-finite error (nothing is
    changed then), or -1.
    """
    for i in range(4):
        if not math.isfinite(e[i]):
            return i
    for i in range(4):
        ei = e[i]
        u = kp[i] * ei + x[i]
        m = umax[i]
        if u > m:
            out = m
            sat[i] = 1
            push = ei > 0.0
        elif u < -m:
            out = -m
            sat[i] = 1
            push = ei < 0.0
        else:
            out = u
            sat[i] = 0
            push = False
        if not anti_windup:
            x[i] = x[i] + kit[i] * ei
        elif not push:
            xn = x[i] + kit[i] * ei
            x[i] = m if xn > m else -m if xn < -m else xn
        y[i] = out
    return -1


pi_step = numba.njit(cache=True)(pi_law)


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
        self._kp = np.array(self.kp)
        self._kit = np.array([k * self.period_s for k in self.ki])   # Ki T per axis
        self._umax = np.array(self.u_max)
        self._x = np.zeros(N_AXES)
        self._sat = np.zeros(N_AXES, np.int64)
        self._y = np.zeros(N_AXES)
        self._e = np.zeros(N_AXES)

    def reset(self) -> None:
        """Integrator to zero, saturation flags cleared."""
        self._x[:] = 0.0
        self._sat[:] = 0

    @property
    def integrator(self) -> np.ndarray:
        """x_k (output unit), shape (4,): the state used by the next step."""
        return self._x.copy()

    @property
    def saturated(self) -> tuple[bool, ...]:
        """Per axis: was the last output at its limit (|u_k| > u_max)?"""
        return tuple(bool(v) for v in self._sat)

    def set_integrator(self, x: Sequence[float] | np.ndarray) -> None:
        """Preload the integrator (e.g. bumpless start); clamped to the output range if anti-windup is on."""
        vals = [float(v) for v in x]
        if len(vals) != N_AXES or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"integrator preload must be {N_AXES} finite values, got {x!r}")
        if self.anti_windup:
            vals = [max(-m, min(m, v)) for v, m in zip(vals, self.u_max, strict=True)]
        self._x[:] = vals

    def step(self, e: Sequence[float] | np.ndarray) -> np.ndarray:
        """One sample: limited output y_k for error e_k (shape (4,)); advances x."""
        self._e[:] = e
        bad = pi_step(self._e, self._x, self._sat, self._kp, self._kit, self._umax, self.anti_windup, self._y)
        if bad >= 0:
            raise ValueError(f"PI error input of axis {bad} is not finite: {self._e[bad]}")
        return self._y.copy()

    def step_list(self, e: Sequence[float]) -> list[float]:
        """:meth:`step` with Python floats in and out."""
        return self.step(e).tolist()
