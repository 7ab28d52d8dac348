"""Converters of the drive electronics: deterministic rounding, D/A and A/D quantisers.

Laws fixed in docs/architecture.md ("Hardware details fixed here"):

- a ``bits``-bit bipolar converter with full scale ``FS`` maps x to
  ``code = clamp(round_half_away(x / FS * 2^(bits-1)), -2^(bits-1), 2^(bits-1) - 1)``
  and back to ``value = code * FS / 2^(bits-1)`` (one LSB = FS / 2^(bits-1));
- axis D/A (Section III.2): w_d [rad/s motor] -> code with FS = w_max, volts = code * Vmax / 2^(bits-1);
- servo A/D (Section III.3): volts -> code with FS = Vmax, w_cmd = code / 2^(bits-1) * w_max;
- current A/D: I [A] -> code with FS = I_fs (per axis).

Dividing or multiplying by 2^(bits-1) is exact in binary floating point, so
``code / 2^(bits-1) * w_max`` and ``code * w_max / 2^(bits-1)`` are bit-identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from scara_common.params import N_AXES, RobotParams

__all__ = [
    "round_half_away",
    "round_half_away_div",
    "round_half_away_array",
    "Quantizer",
    "QuantizerBank",
    "SpeedCommandDA",
    "SpeedCommandAD",
    "current_adc",
    "rha",
    "rha_div",
    "clamp_code",
]


def _round_half_away(x):  # noqa: ANN001, ANN202 - the law, for Python floats and numba alike
    a = abs(x)
    n = math.floor(a)
    if a - n >= 0.5:
        n += 1
    return n if x >= 0 else -n


def _round_half_away_div(num, den):  # noqa: ANN001, ANN202
    q = (2 * abs(num) + den) // (2 * den)
    return q if num >= 0 else -q


def _clamp_code(code, half):  # noqa: ANN001, ANN202
    lo = -half
    hi = half - 1
    return lo if code < lo else hi if code > hi else code


#: the same laws compiled, for the block kernels (numba int64 results)
rha = numba.njit(cache=True)(_round_half_away)
rha_div = numba.njit(cache=True)(_round_half_away_div)
clamp_code = numba.njit(cache=True)(_clamp_code)


def round_half_away(x: float) -> int:
    """Nearest integer to ``x``; exact halves go away from zero (2.5 -> 3, -2.5 -> -3).

    Unlike ``floor(|x| + 0.5)`` this is exact for every float (``|x| - floor(|x|)`` has
    no rounding error), e.g. 0.49999999999999994 -> 0. Raises ValueError on NaN/inf.
    The block kernels use the same source compiled (:data:`rha`).
    """
    if not math.isfinite(x):
        raise ValueError(f"cannot round {x!r} to an integer")
    return int(_round_half_away(x))


def round_half_away_div(num: int, den: int) -> int:
    """round_half_away(num / den) computed exactly in integers (den > 0)."""
    if den <= 0:
        raise ValueError(f"denominator must be positive, got {den}")
    return _round_half_away_div(num, den)


def round_half_away_array(x: np.ndarray) -> np.ndarray:
    """Element-wise :func:`round_half_away` as float64 (exact; no banker's rounding)."""
    a = np.abs(x)
    n = np.floor(a)
    n += (a - n) >= 0.5
    return np.copysign(n, x)


class Quantizer:
    """One bipolar ``bits``-bit converter of full scale ``full_scale`` (any unit).

    ``code(x)``: clamp(round_half_away(x / FS * 2^(bits-1)), -2^(bits-1), 2^(bits-1)-1).
    ``value(code)``: code * FS / 2^(bits-1). ``lsb`` = FS / 2^(bits-1).
    """

    def __init__(self, bits: int, full_scale: float) -> None:
        if not isinstance(bits, int) or isinstance(bits, bool) or not 2 <= bits <= 32:
            raise ValueError(f"bits must be an integer 2..32, got {bits!r}")
        if not (math.isfinite(full_scale) and full_scale > 0):
            raise ValueError(f"full scale must be positive and finite, got {full_scale!r}")
        self.bits = bits
        self.full_scale = float(full_scale)
        self.half = 1 << (bits - 1)
        self.code_min = -self.half
        self.code_max = self.half - 1
        self.lsb = self.full_scale / self.half

    def code(self, x: float) -> int:
        """Converter code of ``x`` (clamped: saturation at both ends)."""
        return _clamp_code(round_half_away(float(x) / self.full_scale * self.half), self.half)

    def value(self, code: int) -> float:
        """Value represented by ``code`` (not clamped: any int is accepted)."""
        return code * self.full_scale / self.half

    def saturated(self, code: int) -> bool:
        """True when ``code`` is at either end of the range."""
        return code <= self.code_min or code >= self.code_max


class QuantizerBank:
    """Four converters of equal resolution and per-axis full scale (A, B, Z, W).

    Same law as :class:`Quantizer`, element-wise; codes are tuples of Python ints.
    """

    def __init__(self, bits: int, full_scales: Sequence[float]) -> None:
        fs = [float(x) for x in full_scales]
        if len(fs) != N_AXES:
            raise ValueError(f"need {N_AXES} full scales (A, B, Z, W), got {len(fs)}")
        self.axes = tuple(Quantizer(bits, f) for f in fs)
        self.bits = bits
        self.half = self.axes[0].half
        self.code_min = -self.half
        self.code_max = self.half - 1
        self.full_scale = np.array(fs)
        self.lsb = self.full_scale / self.half
        self._fs = tuple(fs)

    def codes(self, x: Sequence[float] | np.ndarray) -> tuple[int, int, int, int]:
        """Codes of the four values ``x`` (clamped)."""
        half = self.half
        return tuple(_clamp_code(round_half_away(float(v) / fs * half), half)  # type: ignore[return-value]
                     for v, fs in zip(x, self._fs, strict=True))

    def values(self, codes: Sequence[int]) -> np.ndarray:
        """Values of four codes, shape (4,)."""
        half = self.half
        return np.array([c * fs / half for c, fs in zip(codes, self._fs, strict=True)])

    def values_list(self, codes: Sequence[int]) -> list[float]:
        """Values of four codes as Python floats (fast path for per-tick code)."""
        half = self.half
        return [c * fs / half for c, fs in zip(codes, self._fs, strict=True)]


class SpeedCommandDA:
    """Axis controller D/A (Section III.2): +-w_max [rad/s motor] <-> +-Vmax [V].

    code = clamp(round_half_away(w_d / w_max * 2^(bits-1))); volts = code * Vmax / 2^(bits-1).
    """

    def __init__(self, params: RobotParams) -> None:
        d = params.drive
        self.w_max = tuple(m.max_speed_rad_s for m in params.motors)
        self.vmax_V = d.speed_command_vmax_V
        self.bank = QuantizerBank(d.da_bits, self.w_max)
        self.half = self.bank.half
        self.volt_lsb_V = self.vmax_V / self.half
        self.speed_lsb_rad_s = self.bank.lsb

    def codes(self, w_rad_s: Sequence[float] | np.ndarray) -> tuple[int, int, int, int]:
        """D/A codes of the speed command w_d (rad/s motor); clamped = saturated."""
        return self.bank.codes(w_rad_s)

    def volts(self, codes: Sequence[int]) -> tuple[float, float, float, float]:
        """Analog output (V) of D/A codes."""
        v, h = self.vmax_V, self.half
        return tuple(c * v / h for c in codes)  # type: ignore[return-value]

    def saturated(self, codes: Sequence[int]) -> tuple[bool, ...]:
        return tuple(c <= self.bank.code_min or c >= self.bank.code_max for c in codes)


class SpeedCommandAD:
    """Servo driver A/D of the speed command (Section III.3): volts -> code -> w_cmd (rad/s motor).

    code = clamp(round_half_away(v / Vmax * 2^(bits-1))); w_cmd = code / 2^(bits-1) * w_max.
    """

    def __init__(self, params: RobotParams) -> None:
        d = params.drive
        self.vmax_V = d.speed_command_vmax_V
        self.w_max = tuple(m.max_speed_rad_s for m in params.motors)
        self.q = Quantizer(d.speed_ad_bits, self.vmax_V)
        self.half = self.q.half
        self.speed_lsb_rad_s = np.array(self.w_max) / self.half

    def codes(self, volts: Sequence[float] | np.ndarray) -> tuple[int, int, int, int]:
        """A/D codes of four analog voltages (clamped at +-Vmax)."""
        code = self.q.code
        return tuple(code(v) for v in volts)  # type: ignore[return-value]

    def speed(self, codes: Sequence[int]) -> list[float]:
        """Speed command w_cmd (rad/s motor) of four A/D codes."""
        h = self.half
        return [c / h * w for c, w in zip(codes, self.w_max, strict=True)]


def current_adc(params: RobotParams) -> QuantizerBank:
    """Armature-current A/D (plant senses, servo reads): FS = current_adc_full_scale_A per axis."""
    d = params.drive
    return QuantizerBank(d.current_adc_bits, d.current_adc_full_scale_A)
