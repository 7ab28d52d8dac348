"""Discrete PI (scara_common.pi): P-only, accumulation, limit, anti-windup and recovery."""

from __future__ import annotations

import numpy as np
import pytest
from scara_common.pi import PI


def test_p_only():
    pi = PI(kp=2.0, ki=0.0, period_s=1e-3, u_max=10.0)
    # y = 2 e, limited to +-10: [2, -4, 6, 12 -> 10]
    y = pi.step(np.array([1.0, -2.0, 3.0, 6.0]))
    assert y.tolist() == [2.0, -4.0, 6.0, 10.0]
    assert pi.saturated == (False, False, False, True)
    assert pi.integrator.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_pi_accumulates_forward_euler():
    # Kp = 1, Ki = 100 /s, T = 0.01 s -> Ki T = 1 per sample; constant e = 1:
    # y0 = 1*1 + 0 = 1, x1 = 1; y1 = 1 + 1 = 2, x2 = 2; y2 = 3
    pi = PI(kp=1.0, ki=100.0, period_s=0.01, u_max=100.0)
    ys = [pi.step([1.0, -1.0, 0.5, 0.0])[0] for _ in range(3)]
    assert ys == [1.0, 2.0, 3.0]
    assert pi.integrator.tolist() == [3.0, -3.0, 1.5, 0.0]
    pi.reset()
    assert pi.integrator.tolist() == [0.0] * 4
    assert pi.step([1.0, 0, 0, 0])[0] == 1.0


def test_per_axis_gains():
    pi = PI(kp=[1.0, 2.0, 3.0, 4.0], ki=[0.0, 10.0, 0.0, 0.0], period_s=0.1, u_max=[5.0, 5.0, 5.0, 5.0])
    assert pi.step([1.0, 1.0, 1.0, 1.0]).tolist() == [1.0, 2.0, 3.0, 4.0]
    # axis B: x1 = 10 * 0.1 * 1 = 1 -> y = 2 + 1 = 3
    assert pi.step([1.0, 1.0, 1.0, 2.0]).tolist() == [1.0, 3.0, 3.0, 5.0]


def test_saturation_stops_the_integrator():
    # Kp = 1, Ki T = 1, limit 2.5, e = 1: y = 1, 2, then u = 1 + 2 = 3 > 2.5 -> y = 2.5
    # and the integrator stays at 2 (saturated and e > 0 pushes further).
    aw = PI(kp=1.0, ki=100.0, period_s=0.01, u_max=2.5)
    naive = PI(kp=1.0, ki=100.0, period_s=0.01, u_max=2.5, anti_windup=False)
    e = [1.0, -1.0, 0.0, 0.0]
    out_aw = [aw.step(e)[:2].tolist() for _ in range(6)]
    out_nv = [naive.step(e)[:2].tolist() for _ in range(6)]
    assert out_aw == [[1.0, -1.0], [2.0, -2.0]] + [[2.5, -2.5]] * 4
    assert out_nv == out_aw                                 # the outputs agree while saturated ...
    assert aw.integrator[:2].tolist() == [2.0, -2.0]        # ... but the integrator froze at 2
    assert naive.integrator[:2].tolist() == [6.0, -6.0]     # naive: 6 samples of +-1
    # error reverses: anti-windup leaves saturation at once (u = -1 + 2 = 1),
    # the naive one stays stuck at the limit (u = -1 + 6 = 5 -> 2.5)
    assert aw.step([-1.0, 1.0, 0, 0])[:2].tolist() == [1.0, -1.0]
    assert naive.step([-1.0, 1.0, 0, 0])[:2].tolist() == [2.5, -2.5]


def test_integrator_clamped_to_output_range():
    # Ki only (Kp = 0): u = x never exceeds the limit, but the clamp keeps x <= u_max
    pi = PI(kp=0.0, ki=1000.0, period_s=0.01, u_max=3.0)   # Ki T = 10 per sample
    for _ in range(5):
        pi.step([1.0, -1.0, 0.0, 0.0])
    assert pi.integrator.tolist() == [3.0, -3.0, 0.0, 0.0]
    pi.set_integrator([10.0, -10.0, 1.0, 0.0])
    assert pi.integrator.tolist() == [3.0, -3.0, 1.0, 0.0]


def _first_order_step(pi: PI, r: float, n: int) -> np.ndarray:
    """Plant y' = (u - y) / tau (tau = 0.1 s), forward Euler with T = 0.01 s, step r at k = 0."""
    y, out = 0.0, []
    for _ in range(n):
        u = pi.step([r - y, 0.0, 0.0, 0.0])[0]
        y = y + 0.01 / 0.1 * (u - y)
        out.append(y)
    return np.array(out)


def test_anti_windup_recovers_without_overshoot():
    # PI zero at Ki/Kp = 10 /s cancels the plant pole 1/tau: linear response has no overshoot.
    # Kp = 5: the step of 10 asks u0 = 50, far above the 12 limit -> long saturation.
    r = 10.0
    aw = _first_order_step(PI(5.0, 50.0, 0.01, 12.0), r, 300)
    nv = _first_order_step(PI(5.0, 50.0, 0.01, 12.0, anti_windup=False), r, 300)
    lin = _first_order_step(PI(5.0, 50.0, 0.01, 1e9), r, 300)
    assert lin.max() <= r * (1 + 1e-9)            # reference: no overshoot without the limit
    assert aw.max() <= r * 1.01                   # anti-windup: at most 1 % overshoot
    assert nv.max() >= r * 1.10                   # naive windup overshoots by more than 10 %
    assert abs(aw[-1] - r) < 1e-3 and abs(nv[-1] - r) < 1e-2   # both settle


def test_rejects_bad_parameters_and_inputs():
    with pytest.raises(ValueError):
        PI(kp=-1.0, ki=0.0, period_s=1e-3, u_max=1.0)
    with pytest.raises(ValueError):
        PI(kp=1.0, ki=0.0, period_s=0.0, u_max=1.0)
    with pytest.raises(ValueError):
        PI(kp=1.0, ki=0.0, period_s=1e-3, u_max=0.0)
    with pytest.raises(ValueError):
        PI(kp=1.0, ki=0.0, period_s=1e-3, u_max=1.0).step([np.nan, 0.0, 0.0, 0.0])


def test_list_and_array_paths_identical():
    a = PI([0.84, 0.48, 0.17, 0.1], [42.0, 24.0, 8.5, 5.2], 1e-3, [16.0, 13.5, 11.5, 9.5])
    b = PI([0.84, 0.48, 0.17, 0.1], [42.0, 24.0, 8.5, 5.2], 1e-3, [16.0, 13.5, 11.5, 9.5])
    rng = np.random.default_rng(1)
    for _ in range(200):
        e = rng.normal(0.0, 30.0, 4)
        assert a.step(e).tolist() == b.step_list(e.tolist())
