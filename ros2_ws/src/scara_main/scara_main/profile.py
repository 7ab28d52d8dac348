"""Third-order velocity profile (Section III.1, Eq. 16). ROS-free, numpy only.

"A velocity curve is generated in the third order form"; the position is its integral
(Eq. 16). One profile moves a distance ``D >= 0`` (any unit u: rad, m, or the path
parameter) from rest to rest in three phases, with ``s = t / Ta``:

======================= =============================== ======================================
phase                   velocity v(t)                   position p(t)
======================= =============================== ======================================
accel.  0 <= t < Ta     V (3 s^2 - 2 s^3)               V Ta (s^3 - s^4 / 2)
cruise  Ta <= t < Ta+Tc V                               V Ta / 2 + V (t - Ta)
decel.  Ta+Tc <= t <= T mirror: v(T - t)                D - p_accel(T - t)
======================= =============================== ======================================

``T = 2 Ta + Tc``, ``D = V (Ta + Tc)``. Acceleration ``a = (V / Ta) 6 s (1 - s)`` is zero at both
ends of a ramp and peaks at ``1.5 V / Ta`` (s = 1/2); jerk ``(V / Ta^2)(6 - 12 s)`` is bounded by
``6 V / Ta^2`` (reached at the ramp ends, where it jumps from 0). Velocity and acceleration are
continuous everywhere, jerk is bounded (piecewise continuous).

Sizing from limits ``(v_max, a_max)``: ``Ta = 1.5 V / a_max`` so the peak acceleration is exactly
``a_max``. If ``D < v_max Ta`` no cruise fits: V is reduced to ``sqrt(D a_max / 1.5)`` and Tc = 0.
:meth:`ThirdOrderProfile.stretched` lengthens a profile to a given duration at the same peak
acceleration (V lower, Ta shorter, longer cruise), used to put motion ends on the tick grid.
Before t = 0 the position is 0, from t = T on it is exactly D.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ThirdOrderProfile"]


@dataclass(frozen=True)
class ThirdOrderProfile:
    """Rest-to-rest third-order profile over distance ``distance`` (u) with cruise speed
    ``v`` (u/s), ramp time ``ta_s`` and cruise time ``tc_s`` (s). Build with :meth:`from_limits`."""

    distance: float
    v: float
    ta_s: float
    tc_s: float

    def __post_init__(self) -> None:
        for name in ("distance", "v", "ta_s", "tc_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"profile {name} must be finite and >= 0, got {val!r}")
        if self.distance > 0.0 and (self.v <= 0.0 or self.ta_s <= 0.0):
            raise ValueError("a profile with a positive distance needs v > 0 and ta_s > 0")

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_limits(cls, distance: float, v_max: float, a_max: float) -> ThirdOrderProfile:
        """Fastest profile over ``distance`` (u) with peak speed <= ``v_max`` (u/s) and peak
        acceleration == ``a_max`` (u/s^2); a short move lowers V so no cruise is needed."""
        for name, val in (("distance", distance), ("v_max", v_max), ("a_max", a_max)):
            if not math.isfinite(val):
                raise ValueError(f"{name} must be finite, got {val!r}")
        if distance < 0.0:
            raise ValueError(f"distance must be >= 0, got {distance}")
        if v_max <= 0.0 or a_max <= 0.0:
            raise ValueError(f"v_max and a_max must be > 0, got {v_max}, {a_max}")
        if distance == 0.0:
            return cls(0.0, 0.0, 0.0, 0.0)
        v = v_max
        ta = 1.5 * v / a_max
        if distance < v * ta:  # no room for a cruise: D = V Ta = 1.5 V^2 / a_max
            v = math.sqrt(distance * a_max / 1.5)
            ta = 1.5 * v / a_max
            return cls(float(distance), v, ta, 0.0)
        return cls(float(distance), v, ta, distance / v - ta)

    def stretched(self, duration_s: float) -> ThirdOrderProfile:
        """The same distance and peak acceleration over ``duration_s >= self.duration_s``.

        With ``A = 1.5 V / Ta`` fixed, ``D = V (T - Ta) = V T - 1.5 V^2 / A`` gives the smaller root
        ``V = (T - sqrt(T^2 - 6 D / A)) A / 3``.
        """
        if not math.isfinite(duration_s) or duration_s < self.duration_s * (1.0 - 1e-12):
            raise ValueError(f"cannot shorten a {self.duration_s} s profile to {duration_s} s")
        if self.distance == 0.0 or duration_s == self.duration_s:
            return self if self.distance > 0.0 else ThirdOrderProfile(0.0, 0.0, 0.0, 0.0)
        a = self.peak_accel
        t = float(duration_s)
        disc = max(0.0, t * t - 6.0 * self.distance / a)
        v = (t - math.sqrt(disc)) * a / 3.0
        ta = 1.5 * v / a
        tc = max(0.0, t - 2.0 * ta)
        # re-derive V from D = V (Ta + Tc) so the end point is met to rounding
        v = self.distance / (ta + tc)
        return ThirdOrderProfile(self.distance, v, ta, tc)

    # ------------------------------------------------------------------ properties

    @property
    def duration_s(self) -> float:
        """T = 2 Ta + Tc (s)."""
        return 2.0 * self.ta_s + self.tc_s

    @property
    def peak_accel(self) -> float:
        """1.5 V / Ta (u/s^2); 0 for a zero move."""
        return 1.5 * self.v / self.ta_s if self.ta_s > 0.0 else 0.0

    @property
    def peak_jerk(self) -> float:
        """6 V / Ta^2 (u/s^3); 0 for a zero move."""
        return 6.0 * self.v / (self.ta_s * self.ta_s) if self.ta_s > 0.0 else 0.0

    # ------------------------------------------------------------------ evaluation

    def evaluate(self, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position u, velocity u/s, acceleration u/s^2, jerk u/s^3) at time(s) ``t_s`` (s).

        Vectorised; a scalar time gives 0-d arrays. Exactly ``(0, 0, 0, 0)`` for t <= 0 and
        ``(D, 0, 0, 0)`` for t >= T.
        """
        t = np.asarray(t_s, dtype=float)
        pos = np.zeros_like(t)
        vel = np.zeros_like(t)
        acc = np.zeros_like(t)
        jerk = np.zeros_like(t)
        if self.distance == 0.0:
            return pos, vel, acc, jerk
        v, ta, tc, d = self.v, self.ta_s, self.tc_s, self.distance
        t_end = self.duration_s
        t_dec = ta + tc

        up = (t > 0.0) & (t < ta)
        cruise = (t >= ta) & (t < t_dec)
        down = (t >= t_dec) & (t < t_end)
        done = t >= t_end

        s = t[up] / ta
        pos[up] = v * ta * s**3 * (1.0 - 0.5 * s)
        vel[up] = v * s * s * (3.0 - 2.0 * s)
        acc[up] = (v / ta) * 6.0 * s * (1.0 - s)
        jerk[up] = (v / (ta * ta)) * (6.0 - 12.0 * s)

        pos[cruise] = v * (0.5 * ta + (t[cruise] - ta))
        vel[cruise] = v

        r = (t_end - t[down]) / ta  # time to the end, in ramp units (mirror of the accel phase)
        pos[down] = d - v * ta * r**3 * (1.0 - 0.5 * r)
        vel[down] = v * r * r * (3.0 - 2.0 * r)
        acc[down] = -(v / ta) * 6.0 * r * (1.0 - r)
        jerk[down] = (v / (ta * ta)) * (6.0 - 12.0 * r)

        pos[done] = d
        return pos, vel, acc, jerk

    def breakpoints(self) -> tuple[float, float, float, float]:
        """Phase boundaries (0, Ta, Ta + Tc, T) in s."""
        return (0.0, self.ta_s, self.ta_s + self.tc_s, self.duration_s)
