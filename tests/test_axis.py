"""Axis controller: ten-point interpolation, PI position loop (Eq. 17), D/A codes and saturation."""

from __future__ import annotations

import dataclasses
import math

import pytest
from scara_axis.controller import AxisController
from scara_common.params import load_robot
from scara_common.records import Setpoint, SpeedCommand

TWO_PI = 2.0 * math.pi


def pinned(kp=(30.0, 30.0, 30.0, 30.0), ki=(0.0, 0.0, 0.0, 0.0)):
    """Robot file with the values the hand computations use: CPR 4000/4000/2000/2000,
    w_max 4000/4000/4000/1500 rpm, 12-bit D/A, Vmax 10 V, position gains as given."""
    p = load_robot()
    rpm = (4000.0, 4000.0, 4000.0, 1500.0)
    cpr = (4000, 4000, 2000, 2000)
    motors = tuple(
        dataclasses.replace(m, max_speed_rad_s=r * TWO_PI / 60.0, counts_per_rev=c)
        for m, r, c in zip(p.motors, rpm, cpr, strict=True)
    )
    drive = dataclasses.replace(p.drive, speed_command_vmax_V=10.0, da_bits=12)
    gains = dataclasses.replace(p.gains, position_kp=tuple(kp), position_ki=tuple(ki))
    return dataclasses.replace(p, motors=motors, drive=drive, gains=gains)


def sp(tick, counts):
    return Setpoint(tick=tick, counts=tuple(counts), payload_kg=0.0, q_des=(0.0,) * 4, qd_des=(0.0,) * 4)


def run_period(ctl, start_tick, counts, setpoint):
    """Step the ten samples of one setpoint period with constant encoder counts."""
    refs, cmds = [], []
    for j in range(10):
        k = start_tick + 8 * j
        cmds.append(ctl.step(k, counts, setpoint if j == 0 else None))
        refs.append(ctl.reference_counts)
    return refs, cmds


def test_ten_interpolation_points():
    start = (100, 0, -50, 7)
    ctl = AxisController(pinned(), start_counts=start)
    refs, _ = run_period(ctl, 0, start, sp(0, (200, -25, -50, 10)))
    # A: step +100 -> 100 + 10 (j+1)
    assert [r[0] for r in refs] == [110, 120, 130, 140, 150, 160, 170, 180, 190, 200]
    # B: step -25 (negative, not a multiple of 10): (j+1)(-25)/10 = -2.5, -5, -7.5, ...
    # halves away from zero: -2.5 -> -3, -7.5 -> -8, -12.5 -> -13, -17.5 -> -18, -22.5 -> -23
    assert [r[1] for r in refs] == [-3, -5, -8, -10, -13, -15, -18, -20, -23, -25]
    # Z: no step
    assert [r[2] for r in refs] == [-50] * 10
    # W: step +3: 0.3 -> 0, 0.6 -> 1, 0.9 -> 1, 1.2 -> 1, 1.5 -> 2, 1.8, 2.1, 2.4 -> 2, 2.7 -> 3, 3.0 -> 3
    assert [r[3] for r in refs] == [7, 8, 8, 8, 9, 9, 9, 9, 10, 10]
    # following error = reference - counts (robot held at start)
    assert ctl.following_error_counts == (100, -25, 0, 3)


def test_next_period_starts_from_previous_setpoint():
    ctl = AxisController(pinned(), start_counts=(0, 0, 0, 0))
    run_period(ctl, 0, (0, 0, 0, 0), sp(0, (10, -10, 5, 0)))
    refs, _ = run_period(ctl, 80, (0, 0, 0, 0), sp(80, (30, -31, 5, -15)))
    # S0 = (10, -10, 5, 0), S1 - S0 = (20, -21, 0, -15)
    # A: 10 + 2 (j+1) ; B: -10 + rha(-2.1 (j+1)): -2.1 -> -2, -4.2 -> -4, -6.3 -> -6, -8.4 -> -8,
    #    -10.5 -> -11, -12.6 -> -13, -14.7 -> -15, -16.8 -> -17, -18.9 -> -19, -21
    # W: rha(-1.5 (j+1)): -1.5 -> -2, -3, -4.5 -> -5, -6, -7.5 -> -8, -9, -10.5 -> -11, -12, -13.5 -> -14, -15
    assert [r[0] for r in refs] == [12, 14, 16, 18, 20, 22, 24, 26, 28, 30]
    assert [r[1] for r in refs] == [-12, -14, -16, -18, -21, -23, -25, -27, -29, -31]
    assert [r[2] for r in refs] == [5] * 10
    assert [r[3] for r in refs] == [-2, -3, -5, -6, -8, -9, -11, -12, -14, -15]


def test_default_start_is_the_first_sensed_position():
    ctl = AxisController(pinned())
    ctl.step(0, (5, 5, 5, 5), sp(0, (15, 5, -5, 25)))
    # S_-1 = counts at tick 0 = 5 -> r0 = 5 + rha(0.1 * (10, 0, -10, 20)) = (6, 5, 4, 7)
    assert ctl.reference_counts == (6, 5, 4, 7)


def test_pi_output_and_da_codes():
    ctl = AxisController(pinned(), start_counts=(0, 0, 0, 0))
    # Point 9 of the period reaches the setpoint; hold the setpoint at the counts so r = S0 - 0
    # at point 0 the reference is S0/10: choose S0 = 10 e so e(point 0) = e.
    cmd = ctl.step(0, (0, 0, 0, 0), sp(0, (1000, -1000, -500, 30)))
    assert ctl.following_error_counts == (100, -100, -50, 3)
    # A: e = 100 counts = 100 * 2 pi / 4000 rad = 0.15708 rad; w_d = 30 * 0.15708 = 4.7124 rad/s
    #    w_d / w_max = 30 * 100 * 60 / (4000 * 4000) = 0.01125; * 2048 = 23.04 -> code 23
    # B: -23.  Z: CPR 2000: 30 * (-50) * 60 / (2000 * 4000) = -0.01125 -> -23.04 -> -23
    # W: CPR 2000, w_max 1500 rpm: 30 * 3 * 60 / (2000 * 1500) = 0.0018; * 2048 = 3.6864 -> 4
    assert ctl.speed_demand_rad_s[0] == pytest.approx(30 * 100 * TWO_PI / 4000, rel=1e-14)
    assert cmd == SpeedCommand(tick=0, da_code=(23, -23, -23, 4), volts=(23 * 10 / 2048, -23 * 10 / 2048,
                                                                         -23 * 10 / 2048, 4 * 10 / 2048))


def test_position_integral_term():
    # Ki = 100 /s^2 on A: x1 = Ki T e_rad = 100 * 0.0016 * e_rad -> w_d(1) = (30 + 0.16) e_rad(1)... with
    # e(0) = e(1) = E rad (robot and reference at the same offset): w_d(1) = 30 E + 0.16 E = 30.16 E
    ctl = AxisController(pinned(ki=(100.0, 0.0, 0.0, 0.0)), start_counts=(0, 0, 0, 0))
    ctl.step(0, (0, 0, 0, 0), sp(0, (0, 0, 0, 0)))
    ctl.step(8, (-40, 0, 0, 0), None)     # e = 40 counts
    e_rad = 40 * TWO_PI / 4000
    assert ctl.speed_demand_rad_s[0] == pytest.approx(30 * e_rad, rel=1e-14)
    ctl.step(16, (-40, 0, 0, 0), None)
    assert ctl.speed_demand_rad_s[0] == pytest.approx(30.16 * e_rad, rel=1e-14)


def test_da_saturation():
    ctl = AxisController(pinned(), start_counts=(0, 0, 0, 0))
    # e = 20000 counts on A: w_d / w_max = 20000 * 1.125e-4 = 2.25 -> limited to w_max -> 2048 -> 2047
    cmd = ctl.step(0, (-20000, 20000, 0, 0), sp(0, (0, 0, 0, 0)))
    assert cmd.da_code[:2] == (2047, -2048)
    assert cmd.volts[:2] == (9.9951171875, -10.0)
    assert ctl.speed_demand_rad_s[:2] == (4000 * TWO_PI / 60, -4000 * TWO_PI / 60)
    assert ctl.status()["da_saturated_axes"] == "A,B"


def test_setpoint_rules():
    ctl = AxisController(pinned())
    with pytest.raises(ValueError):
        ctl.step(0, (0, 0, 0, 0), None)                 # setpoint required at k % 80 == 0
    with pytest.raises(ValueError):
        ctl.step(4, (0, 0, 0, 0), None)                 # only at k % 8 == 0
    with pytest.raises(ValueError):
        ctl.step(0, (0, 0, 0, 0), sp(80, (0, 0, 0, 0)))  # wrong stamp
    ctl.step(0, (0, 0, 0, 0), sp(0, (10, 0, 0, 0)))
    ctl.step(8, (0, 0, 0, 0), sp(0, (10, 0, 0, 0)))     # the held setpoint again is fine
    with pytest.raises(ValueError):
        ctl.step(24, (0, 0, 0, 0), None)                # skipped a sample
    for k in range(16, 80, 8):
        ctl.step(k, (0, 0, 0, 0), None)
    with pytest.raises(ValueError):
        ctl.step(80, (0, 0, 0, 0), None)                # next setpoint missing


def test_status_and_reset_are_deterministic():
    a, b = AxisController(pinned()), AxisController(pinned())
    for ctl in (a, b):
        run_period(ctl, 0, (1, 2, 3, 4), sp(0, (101, -2, 3, 4)))
    assert a.status() == b.status()
    assert a.status()["following_error_counts"] == "100, -4, 0, 0"
    a.reset()
    refs, _ = run_period(a, 0, (1, 2, 3, 4), sp(0, (101, -2, 3, 4)))
    assert a.status() == b.status()
