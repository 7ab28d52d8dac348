"""Third-order velocity profile (scara_main.profile): shape, continuity, limits, exact ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scara_main.profile import ThirdOrderProfile


def _eval(p: ThirdOrderProfile, t):
    return [np.asarray(x) for x in p.evaluate(t)]


def test_hand_computed_values_with_cruise():
    # D = 2, V = 1, A = 3: Ta = 1.5 V / A = 0.5, Tc = D / V - Ta = 1.5, T = 2.5
    p = ThirdOrderProfile.from_limits(2.0, 1.0, 3.0)
    assert p.ta_s == pytest.approx(0.5) and p.tc_s == pytest.approx(1.5)
    assert p.duration_s == pytest.approx(2.5)
    # mid-ramp s = 1/2: v = V (3/4 - 1/4) = 0.5, p = V Ta (1/8 - 1/32) = 0.046875, a = 1.5 V/Ta = 3, j = 0
    pos, vel, acc, jerk = _eval(p, 0.25)
    assert (pos, vel, acc, jerk) == pytest.approx((0.046875, 0.5, 3.0, 0.0), abs=1e-12)
    # end of ramp: p = V Ta / 2 = 0.25, v = V; cruise at t = 1.0: p = 0.25 + 0.5 = 0.75
    assert _eval(p, 0.5)[0] == pytest.approx(0.25) and _eval(p, 0.5)[1] == pytest.approx(1.0)
    assert _eval(p, 1.0)[0] == pytest.approx(0.75)
    # decel mid-ramp (t = T - 0.25): symmetric: p = D - 0.046875, v = 0.5, a = -3
    pos, vel, acc, _ = _eval(p, 2.25)
    assert (pos, vel, acc) == pytest.approx((2.0 - 0.046875, 0.5, -3.0), abs=1e-12)
    assert p.peak_accel == pytest.approx(3.0)
    assert p.peak_jerk == pytest.approx(6.0 * 1.0 / 0.25)


def test_short_move_lowers_speed_no_cruise():
    # D = 0.1 < V Ta = 0.5: V' = sqrt(D A / 1.5) = sqrt(0.2), Tc = 0, peak accel still A
    p = ThirdOrderProfile.from_limits(0.1, 1.0, 3.0)
    assert p.tc_s == 0.0
    assert p.v == pytest.approx(math.sqrt(0.2))
    assert p.peak_accel == pytest.approx(3.0)
    t = np.linspace(0.0, p.duration_s, 20001)
    pos, vel, acc, _ = _eval(p, t)
    assert vel.max() == pytest.approx(math.sqrt(0.2), rel=1e-6)
    assert np.abs(acc).max() <= 3.0 * (1 + 1e-12)
    assert pos[-1] == 0.1


@pytest.mark.parametrize("dist,v,a", [(2.0, 1.0, 3.0), (0.1, 1.0, 3.0), (1.7453, 3.1416, 13.09), (1e-6, 2.0, 5.0)])
def test_continuity_limits_and_exact_end(dist, v, a):
    p = ThirdOrderProfile.from_limits(dist, v, a)
    T = p.duration_s
    eps = 1e-9 * max(T, 1e-3)
    for b in p.breakpoints():
        lo, hi = _eval(p, b - eps), _eval(p, b + eps)
        # velocity and acceleration continuous at every breakpoint (both sides agree)
        assert abs(lo[1] - hi[1]) <= 10 * p.peak_accel * eps + 1e-12
        assert abs(lo[2] - hi[2]) <= 10 * p.peak_jerk * eps + 1e-12
    t = np.linspace(-0.1 * T, 1.1 * T, 40001)
    pos, vel, acc, jerk = _eval(p, t)
    assert np.all(vel >= 0.0)                       # positive move never goes backwards
    assert vel.max() <= p.v * (1 + 1e-12) and p.v <= v * (1 + 1e-12)
    assert np.abs(acc).max() <= a * (1 + 1e-9)
    assert np.abs(jerk).max() <= p.peak_jerk * (1 + 1e-12)
    assert p.peak_jerk == pytest.approx(6.0 * p.v / p.ta_s**2)
    # numerical jerk (finite difference of the acceleration) is bounded by 6 V / Ta^2 too
    dt = t[1] - t[0]
    assert np.abs(np.diff(acc) / dt).max() <= p.peak_jerk * (1 + 1e-6)
    # exact end points: 0 before/at 0, exactly D at and after T
    assert _eval(p, 0.0)[0] == 0.0 and _eval(p, -1.0)[0] == 0.0
    assert _eval(p, T)[0] == dist and _eval(p, T + 1.0)[0] == dist
    assert _eval(p, T)[1] == 0.0


def test_position_is_integral_of_velocity_eq16():
    p = ThirdOrderProfile.from_limits(1.3, 0.9, 2.0)
    t = np.linspace(0.0, p.duration_s, 200001)
    pos, vel, acc, _ = _eval(p, t)
    integ = np.concatenate([[0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(t))])
    assert np.abs(integ - pos).max() < 1e-9
    # and acceleration is the derivative of velocity
    dv = np.gradient(vel, t)
    assert np.abs(dv - acc)[1:-1].max() < 1e-4


def test_stretched_keeps_peak_accel_and_end():
    p = ThirdOrderProfile.from_limits(1.0, 2.0, 4.0)
    for T in (p.duration_s, p.duration_s + 1e-4, p.duration_s * 1.5, p.duration_s * 4):
        q = p.stretched(T)
        assert q.duration_s == pytest.approx(T, rel=1e-12)
        assert q.peak_accel == pytest.approx(4.0, rel=1e-9)
        assert q.v <= p.v * (1 + 1e-12)
        assert _eval(q, q.duration_s)[0] == 1.0
        ts = np.linspace(0, q.duration_s, 5001)
        assert np.abs(np.diff(_eval(q, ts)[0])).max() > 0  # it moves
    with pytest.raises(ValueError):
        p.stretched(p.duration_s * 0.9)


def test_zero_and_invalid():
    z = ThirdOrderProfile.from_limits(0.0, 1.0, 1.0)
    assert z.duration_s == 0.0 and _eval(z, 0.3)[0] == 0.0
    for args in [(-1.0, 1.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, -2.0), (math.nan, 1.0, 1.0), (1.0, math.inf, 1.0)]:
        with pytest.raises(ValueError):
            ThirdOrderProfile.from_limits(*args)


@settings(max_examples=60, deadline=None)
@given(
    d=st.floats(1e-6, 10.0), v=st.floats(1e-2, 10.0), a=st.floats(1e-2, 100.0),
)
def test_property_limits_and_end(d, v, a):
    p = ThirdOrderProfile.from_limits(d, v, a)
    t = np.linspace(0.0, p.duration_s, 2001)
    pos, vel, acc, _ = _eval(p, t)
    assert pos[-1] == d
    assert np.all(np.diff(pos) >= -1e-15 * d)
    assert vel.max() <= v * (1 + 1e-9)
    assert np.abs(acc).max() <= a * (1 + 1e-9)
