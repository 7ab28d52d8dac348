"""PWM generator (Fig. 4: centred pulses, dead and storage time) and FTI merge (Fig. 5)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scara_common.params import load_robot
from scara_servo.pwm import PwmGenerator, merge_fti


def pinned():
    """Tc = 100 us (2 cycles per 200 us tick), 50 ns timer, dead 4 us, storage 2 us."""
    p = load_robot()
    drive = dataclasses.replace(
        p.drive, pwm_carrier_period_ns=100_000, pwm_pulses_per_period=2, pwm_timer_resolution_ns=50,
        dead_time_ns=4_000, storage_time_ns=2_000,
    )
    return dataclasses.replace(p, drive=drive)


@pytest.fixture
def gen():
    return PwmGenerator(pinned())


def column(sched, i):
    return [s[i] for s in sched.states]


def test_zero_duty_is_one_freewheel_interval(gen):
    s = gen.schedule(7, [0.0, 0.0, 0.0, 0.0])
    assert s.tick == 7 and s.starts_ns == (0,) and s.states == ((0, 0, 0, 0),)
    assert s.duty == (0.0, 0.0, 0.0, 0.0)


def test_half_duty(gen):
    s = gen.schedule(0, [0.5, 0.0, 0.0, 0.0])
    # half-width = 0.5 * 100 us / 2 = 25 us = 500 timer steps; centres at 50 us and 150 us
    # cycle 0: on_cmd 25 us + dead 4 us = 29 us; off_cmd 75 us + storage 2 us = 77 us
    # cycle 1: 129 us, 177 us.  T1 off, T2 on, T3 off, T4 on, T5 off.
    assert s.starts_ns == (0, 29_000, 77_000, 129_000, 177_000)
    assert column(s, 0) == [0, 1, 0, 1, 0]
    assert column(s, 1) == [0] * 5


def test_full_duty_is_limited(gen):
    assert gen.duty_max == 0.96                         # 1 - 2 * 2 us / 100 us
    s = gen.schedule(0, [1.0, 0.0, 0.0, 0.0])
    # |d| -> 0.96: half-width 48 us; on_cmd 2 us + 4 us = 6 us; off_cmd 98 us + 2 us = 100 us (cycle end)
    # cycle 1: 106 us, 200 us = end of the period (no T5)
    assert s.starts_ns == (0, 6_000, 100_000, 106_000)
    assert column(s, 0) == [0, 1, 0, 1]
    assert s.duty[0] == 0.96


def test_negative_duty_selects_minus_dcv(gen):
    s = gen.schedule(0, [0.0, -0.5, 0.0, 0.0])
    assert s.starts_ns == (0, 29_000, 77_000, 129_000, 177_000)
    assert column(s, 1) == [0, -1, 0, -1, 0]
    assert column(s, 0) == [0] * 5
    # -1.5 is limited to -0.96: pulses [6, 100) us and [106, 200) us at -DCV
    s = gen.schedule(0, [0.0, 0.0, 0.0, -1.5])
    assert s.duty[3] == -0.96
    assert s.starts_ns == (0, 6_000, 100_000, 106_000) and column(s, 3) == [0, -1, 0, -1]
    assert gen.per_motor_edges(-1.5) == [(6_000, -1), (100_000, 0), (106_000, -1), (200_000, 0)]


def test_timer_grid_rounding(gen):
    # d = 1/16: half-width 0.0625 * 1000 steps = 62.5 -> 63 steps (half away) = 3150 ns
    # on = 50000 - 3150 + 4000 = 50850; off = 50000 + 3150 + 2000 = 55150
    assert gen.per_motor_edges(0.0625) == [(50_850, 1), (55_150, 0), (150_850, 1), (155_150, 0)]
    # d = 0.3333: 333.3 -> 333 steps = 16650 ns -> on 37350, off 68650
    assert gen.per_motor_edges(0.3333)[:2] == [(37_350, 1), (68_650, 0)]


def test_dead_time_edge_cases(gen):
    # applied width = 2 h * 50 ns + 2 us - 4 us > 0  <=>  h > 20 steps  <=>  |d| > 0.02
    assert gen.per_motor_edges(0.01) == []       # commanded 1 us < dead-storage 2 us: pulse disappears
    assert gen.per_motor_edges(0.02) == []       # exactly at the boundary: width 0 -> dropped
    assert gen.per_motor_edges(-0.02) == []
    # d = 0.021: h = 21 steps = 1050 ns -> on 50000 - 1050 + 4000 = 52950, off 50000 + 1050 + 2000 = 53050
    assert gen.per_motor_edges(0.021) == [(52_950, 1), (53_050, 0), (152_950, 1), (153_050, 0)]
    s = gen.schedule(0, [0.015, -0.02, 0.0, 0.019])
    assert s.starts_ns == (0,) and s.states == ((0, 0, 0, 0),)


def test_four_motors_give_17_intervals(gen):
    s = gen.schedule(3, [0.9, -0.6, 0.3, -0.15])
    # half-widths: A 45 us, B 30 us, Z 15 us, W 7.5 us; on = 50 - w + 4, off = 50 + w + 2 (us), +100 us
    # A: 9, 97 | B: 24, 82 | Z: 39, 67 | W: 46.5, 59.5   (and the same + 100 us)
    first = [0, 9_000, 24_000, 39_000, 46_500, 59_500, 67_000, 82_000, 97_000]
    assert s.starts_ns == tuple(first + [t + 100_000 for t in first[1:]])
    half = [
        (0, 0, 0, 0), (1, 0, 0, 0), (1, -1, 0, 0), (1, -1, 1, 0), (1, -1, 1, -1),
        (1, -1, 1, 0), (1, -1, 0, 0), (1, 0, 0, 0), (0, 0, 0, 0),
    ]
    assert s.states == tuple(half + half[1:])
    assert len(s.starts_ns) == 17 == 4 * 4 + 1


def test_coinciding_edges_give_fewer_intervals(gen):
    s = gen.schedule(0, [0.5, -0.3, 0.5, -0.3])
    # A and Z share edges (29, 77 us), B and W share theirs (39, 67 us): 2 * 4 + 1 = 9 intervals
    assert s.starts_ns == (0, 29_000, 39_000, 67_000, 77_000, 129_000, 139_000, 167_000, 177_000)
    assert s.states[2] == (1, -1, 1, -1) and s.states[4] == (0, 0, 0, 0)


def test_merge_fti_directly():
    # one motor's off edge coincides with another's on edge -> one boundary
    starts, states = merge_fti([[(1000, 1), (3000, 0)], [(3000, -1), (5000, 0)]], 10_000)
    assert starts == (0, 1000, 3000, 5000)
    assert states == ((0, 0), (1, 0), (0, -1), (0, 0))
    # a boundary where nothing changes is dropped; an edge at the period end is ignored
    starts, states = merge_fti([[(1000, 1), (2000, 1), (10_000, 0)]], 10_000)
    assert starts == (0, 1000) and states == ((0,), (1,))
    # an edge at t = 0 sets the first interval's state (no zero-length interval)
    starts, states = merge_fti([[(0, 1), (4000, 0)], []], 10_000)
    assert starts == (0, 4000) and states == ((1, 0), (0, 0))
    with pytest.raises(ValueError):
        merge_fti([[(12_000, 1)]], 10_000)
    with pytest.raises(ValueError):
        merge_fti([[(3000, 1), (2000, 0)]], 10_000)
    with pytest.raises(ValueError):
        merge_fti([[(3000, 2)]], 10_000)


def test_schedule_invariants_and_on_time(gen):
    """For random duties: contract invariants, and each motor's on-time equals the closed form
    2 cycles * max(0, 2 h t_res + t_storage - t_dead) with h = round_half_away(|d| * 1000)."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        d = rng.uniform(-1.1, 1.1, 4)
        s = gen.schedule(0, d)
        st = s.starts_ns
        assert st[0] == 0 and all(a < b for a, b in zip(st, st[1:], strict=False)) and st[-1] < 200_000
        assert len(st) == len(s.states) <= 17
        assert all(a != b for a, b in zip(s.states, s.states[1:], strict=False))
        ends = st[1:] + (200_000,)
        for i in range(4):
            on = sum(e - b for b, e, x in zip(st, ends, s.states, strict=True) if x[i] != 0)
            a = min(abs(d[i]), 0.96)
            h = int(np.floor(a * 1000 + 0.5))
            assert on == 2 * max(0, 2 * h * 50 + 2_000 - 4_000)
            signs = {x[i] for x in s.states} - {0}
            assert signs <= {1 if d[i] > 0 else -1}


def test_rejects_bad_duty(gen):
    with pytest.raises(ValueError):
        gen.schedule(0, [np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        gen.schedule(0, [0.1, 0.2, 0.3])
