"""Converters: half-away rounding, clamping, D/A and A/D laws (docs/architecture.md), LSB sizes."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from scara_common.converters import (
    Quantizer,
    QuantizerBank,
    SpeedCommandAD,
    SpeedCommandDA,
    current_adc,
    round_half_away,
    round_half_away_array,
    round_half_away_div,
)
from scara_common.params import load_robot

TWO_PI = 2.0 * math.pi


def pinned():
    """The robot file with the converter values these hand computations assume."""
    p = load_robot()
    rpm = (4000.0, 4000.0, 4000.0, 1500.0)
    motors = tuple(
        dataclasses.replace(m, max_speed_rad_s=r * TWO_PI / 60.0) for m, r in zip(p.motors, rpm, strict=True)
    )
    drive = dataclasses.replace(
        p.drive, speed_command_vmax_V=10.0, da_bits=12, speed_ad_bits=12, current_adc_bits=12,
        current_adc_full_scale_A=(25.0, 20.0, 20.0, 15.0),
    )
    return dataclasses.replace(p, motors=motors, drive=drive)


# ------------------------------------------------------------------ rounding

@pytest.mark.parametrize(
    "x, expected",
    [
        (0.5, 1), (-0.5, -1), (1.5, 2), (2.5, 3), (-2.5, -3),   # halves go away from zero
        (2.4999999999999996, 2), (-2.4999999999999996, -2),
        (0.49999999999999994, 0),   # largest double below 0.5: floor(x + 0.5) would give 1
        (-0.49999999999999994, 0),
        (3.7, 4), (-3.7, -4), (0.0, 0), (-0.0, 0), (1e15 + 0.5, 1_000_000_000_000_001),
    ],
)
def test_round_half_away(x, expected):
    assert round_half_away(x) == expected
    assert isinstance(round_half_away(x), int)


def test_round_half_away_is_not_bankers():
    # Python's round() rounds half to even: round(2.5) == 2, round(0.5) == 0.
    assert round(2.5) == 2 and round_half_away(2.5) == 3
    assert round(0.5) == 0 and round_half_away(0.5) == 1


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf])
def test_round_half_away_rejects_non_finite(x):
    with pytest.raises(ValueError):
        round_half_away(x)


def _ref_div(num: int, den: int) -> int:
    # independent formulation with exact rationals: sign * floor(|f| + 1/2)
    f = Fraction(num, den)
    m = math.floor(abs(f) + Fraction(1, 2))
    return m if f >= 0 else -m


def test_round_half_away_div_against_fractions():
    # hand samples: 15/10 = 1.5 -> 2; -15/10 -> -2; 25/10 -> 3; -5/10 -> -1; 4/10 -> 0; 14/10 -> 1
    assert [round_half_away_div(n, 10) for n in (15, -15, 25, -5, 4, 14)] == [2, -2, 3, -1, 0, 1]
    for num in range(-300, 301):
        for den in (1, 3, 7, 10):
            assert round_half_away_div(num, den) == _ref_div(num, den), (num, den)
    with pytest.raises(ValueError):
        round_half_away_div(1, 0)


def test_round_half_away_array_matches_scalar():
    xs = np.array([0.5, -0.5, 1.5, -2.5, 0.49999999999999994, 3.2, -3.7, 0.0, 1234.5])
    assert round_half_away_array(xs).tolist() == [float(round_half_away(x)) for x in xs]


# ------------------------------------------------------------------ quantizer

def test_quantizer_lsb_and_clamping():
    q = Quantizer(12, 10.0)
    # 2^(12-1) = 2048 codes per full scale; LSB = 10 V / 2048 = 0.0048828125 V
    assert q.half == 2048 and q.lsb == 0.0048828125
    assert (q.code_min, q.code_max) == (-2048, 2047)
    assert q.code(10.0) == 2047        # 10/10 * 2048 = 2048 -> clamped to 2047
    assert q.code(-10.0) == -2048      # -2048 is representable
    assert q.code(25.0) == 2047 and q.code(-25.0) == -2048
    assert q.code(0.00244140625) == 1  # exactly half an LSB: 0.5 -> 1 (away from zero)
    assert q.code(-0.00244140625) == -1
    assert q.code(0.0024) == 0         # 0.0024/10*2048 = 0.49152 -> 0
    assert q.code(1.0) == 205          # 1/10*2048 = 204.8 -> 205
    assert q.value(2047) == 9.9951171875 and q.value(-2048) == -10.0
    assert q.value(205) == 1.0009765625   # 205 * 10 / 2048
    assert q.saturated(2047) and q.saturated(-2048) and not q.saturated(2046)


def test_quantizer_validates():
    with pytest.raises(ValueError):
        Quantizer(1, 10.0)
    with pytest.raises(ValueError):
        Quantizer(12, 0.0)
    with pytest.raises(ValueError):
        QuantizerBank(12, (1.0, 2.0, 3.0))


def test_quantizer_round_trip_every_code():
    q = Quantizer(8, 3.3)
    for c in range(-128, 128):
        assert q.code(q.value(c)) == c


# ------------------------------------------------------------------ speed command D/A and A/D

def test_speed_da_codes_volts_and_saturation():
    da = SpeedCommandDA(pinned())
    w_max_a = 4000 * TWO_PI / 60   # 418.879 rad/s
    # LSB in speed: 418.879 / 2048 = 0.20453 rad/s (A); in volts 10 / 2048 V
    assert da.speed_lsb_rad_s[0] == pytest.approx(w_max_a / 2048, rel=1e-15)
    assert da.volt_lsb_V == 10.0 / 2048
    # A: 100 rad/s -> 100/418.879*2048 = 488.92 -> 489; B: -100 -> -489
    # Z: 0 -> 0; W (w_max = 1500 rpm = 157.08 rad/s): 10 -> 10/157.08*2048 = 130.38 -> 130
    codes = da.codes([100.0, -100.0, 0.0, 10.0])
    assert codes == (489, -489, 0, 130)
    assert da.volts(codes) == (489 * 10 / 2048, -489 * 10 / 2048, 0.0, 130 * 10 / 2048)
    # saturation: beyond +-w_max -> +2047 / -2048, i.e. +9.995 V / -10 V
    codes = da.codes([1000.0, -1000.0, w_max_a, -w_max_a])
    assert codes == (2047, -2048, 2047, -2048)
    assert da.volts(codes) == (9.9951171875, -10.0, 9.9951171875, -10.0)
    assert da.saturated(codes) == (True, True, True, True)


def test_speed_ad_and_da_round_trip():
    p = pinned()
    da, ad = SpeedCommandDA(p), SpeedCommandAD(p)
    # every D/A code survives D/A -> volts -> A/D (same resolution, same full scale)
    for c in range(-2048, 2048, 7):
        codes = (c, -c if c > -2048 else 2047, c // 2, 0)
        assert ad.codes(da.volts(codes)) == codes
    # A/D: 1.0 V -> 204.8 -> 205 -> w = 205/2048 * 418.879 = 41.929 rad/s
    assert ad.codes([1.0, -1.0, 12.0, -12.0]) == (205, -205, 2047, -2048)
    w = ad.speed((205, -205, 2047, -2048))
    assert w[0] == pytest.approx(205 / 2048 * 4000 * TWO_PI / 60, rel=1e-15)
    assert w[3] == pytest.approx(-1500 * TWO_PI / 60, rel=1e-15)      # -2048/2048 * w_max(W)
    # round trip of a speed: w -> D/A -> A/D -> w within half a speed LSB
    for wa in (0.1, 3.3, -77.7, 400.0):
        back = ad.speed(ad.codes(da.volts(da.codes([wa, 0.0, 0.0, 0.0]))))[0]
        assert abs(back - wa) <= 0.5 * da.speed_lsb_rad_s[0] + 1e-12


def test_current_adc():
    adc = current_adc(pinned())
    # A: FS 25 A -> LSB 25/2048 = 0.01220703125 A; 1.0 A -> 81.92 -> 82 -> 1.0009765625 A
    assert adc.lsb.tolist() == [25 / 2048, 20 / 2048, 20 / 2048, 15 / 2048]
    assert adc.codes([1.0, -1.0, 30.0, -30.0]) == (82, -102, 2047, -2048)   # B: -1/20*2048 = -102.4 -> -102
    assert adc.values((82, -102, 2047, -2048)).tolist() == [
        82 * 25 / 2048, -102 * 20 / 2048, 2047 * 20 / 2048, -15.0,
    ]
    assert adc.values_list((82, 0, 0, 0)) == [1.0009765625, 0.0, 0.0, 0.0]
