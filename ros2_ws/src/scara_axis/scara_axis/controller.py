"""Axis controller (Section III.2): linear interpolation, PI position loop (Eq. 17), D/A.

Runs at ticks k with k % 8 == 0 (T1 = 1.6 ms); setpoint S_n arrives at k = 80 n and is
the encoder count of the plan at the END of its 16 ms period (docs/architecture.md, step 3):

    r_k   = S_{n-1} + round_half_away((j + 1) (S_n - S_{n-1}) / 10),  j = (k % 80) / 8 in 0..9
    e_k   = r_k - counts(k)                                   [counts]
    w_d   = Kp e + Ki int e dt,  e = e_k * 2 pi / CPR [rad motor]   (Eq. 17, scara_common.pi,
            limited to +-w_max so the integrator cannot wind up behind the D/A limit)
    code  = clamp(round_half_away(w_d / w_max * 2^(bits-1)), -2^(bits-1), 2^(bits-1) - 1)
    volts = code * Vmax / 2^(bits-1)

Protection (docs/faults.md): when |e_k| of an axis exceeds
``protection.following_error_limit_counts`` on ``protection.following_error_samples`` consecutive
samples (the lag-monitoring filter time) the controller trips (one ``following_error`` Fault per
axis over the limit, in ``faults``): from that sample on it outputs code 0 (0 V) on every axis with
``SpeedCommand.enabled = False``; whoever composes the cores then calls ``ServoDriver.disable``.

so r_k reaches S_n at j = 9 (k = 80 n + 72) and, on a linear piece of the plan, r equals
theta_d(t_k + 1.6 ms). The rounding is exact integer arithmetic.

S_{-1} (the start of the first interpolation) is ``start_counts`` when given, otherwise the
encoder counts of the first tick stepped (the robot is at rest at its start position),
so the first 16 ms ramp from where the robot is to setpoint 0 (the plan at t = 16 ms).

================= ================================================ ==========
counts            encoder counts (4 ints) of Sensors(k)             input
setpoint          Setpoint S_n, required when k % 80 == 0           input
SpeedCommand      D/A codes and volts (4)                           output
================= ================================================ ==========
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from scara_common.converters import SpeedCommandDA, round_half_away_div
from scara_common.faults import Fault, FaultLatch
from scara_common.params import AXES, N_AXES, RobotParams
from scara_common.pi import PI
from scara_common.records import Setpoint, SpeedCommand

__all__ = ["AxisController"]


def _ints(counts: Sequence[int], what: str) -> tuple[int, ...]:
    c = tuple(counts)
    if len(c) != N_AXES or not all(isinstance(x, int) and not isinstance(x, bool) for x in c):
        raise ValueError(f"{what} must be {N_AXES} Python ints, got {counts!r}")
    return c


class AxisController(FaultLatch):
    """Four-axis position controller: ten interpolated points per setpoint, PI, D/A."""

    UNIT = "axis"

    def __init__(self, params: RobotParams, *, start_counts: Sequence[int] | None = None) -> None:
        t = params.timing
        g = params.gains
        self.params = params
        self.period_ticks = t.position_ticks
        self.main_ticks = t.main_ticks
        self.points = t.main_ticks // t.position_ticks   # 10
        self.period_s = t.position_ticks * t.tick_ns * 1e-9
        self.da = SpeedCommandDA(params)
        self.w_max = self.da.w_max
        self.pi = PI(g.position_kp, g.position_ki, self.period_s, self.w_max)
        self._rad_per_count = tuple(2.0 * math.pi / m.counts_per_rev for m in params.motors)
        self._start_counts = None if start_counts is None else _ints(start_counts, "start_counts")
        pr = params.protection
        self.following_error_limit_counts: tuple[int, ...] | None = (
            None if pr is None else tuple(pr.following_error_limit_counts)
        )
        self.following_error_samples = 1 if pr is None else pr.following_error_samples
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first tick."""
        self.pi.reset()
        self._last_tick: int | None = None
        self._prev_sp: tuple[int, ...] | None = self._start_counts   # S_{n-1}
        self._sp: tuple[int, ...] | None = None                      # S_n
        self._sp_tick: int | None = None
        self._ref: tuple[int, ...] = (0,) * N_AXES
        self._err: tuple[int, ...] = (0,) * N_AXES
        self._w_d = [0.0] * N_AXES
        self._cmd: SpeedCommand | None = None
        self._over = [0] * N_AXES   # consecutive samples with |e| above the limit
        self._reset_faults()

    # ------------------------------------------------------------------ step

    def reference(self, j: int) -> tuple[int, ...]:
        """Interpolated target r of point j (0..9) of the current setpoint (counts)."""
        if self._sp is None or self._prev_sp is None:
            raise ValueError("no setpoint yet")
        n = self.points
        return tuple(
            a + round_half_away_div((j + 1) * (b - a), n) for a, b in zip(self._prev_sp, self._sp, strict=True)
        )

    def step(self, tick: int, counts: Sequence[int], setpoint: Setpoint | None) -> SpeedCommand:
        """One 1.6 ms sample at ``tick`` (tick % 8 == 0)."""
        if tick % self.period_ticks:
            raise ValueError(f"axis controller runs at ticks that are multiples of {self.period_ticks}, got {tick}")
        if self._last_tick is not None and tick != self._last_tick + self.period_ticks:
            raise ValueError(f"axis controller ticks must be consecutive samples: got {tick} after {self._last_tick}")
        c = _ints(counts, "counts")
        period_tick = tick - tick % self.main_ticks
        if tick % self.main_ticks == 0:
            if setpoint is None:
                raise ValueError(f"tick {tick}: a new position setpoint is required every {self.main_ticks} ticks")
            if setpoint.tick != tick:
                raise ValueError(f"tick {tick}: setpoint is stamped {setpoint.tick}")
            sp = _ints(setpoint.counts, "setpoint counts")
            if self._prev_sp is None:       # first setpoint, no start_counts: start where the robot is
                self._prev_sp = c
            elif self._sp is not None:
                self._prev_sp = self._sp
            self._sp, self._sp_tick = sp, tick
        else:
            if self._sp is None or self._sp_tick != period_tick:
                raise ValueError(f"tick {tick}: no setpoint for the period starting at tick {period_tick}")
            if setpoint is not None and (setpoint.tick != period_tick or tuple(setpoint.counts) != self._sp):
                raise ValueError(f"tick {tick}: setpoint stamped {setpoint.tick} differs from the one held")

        j = (tick % self.main_ticks) // self.period_ticks
        self._ref = ref = self.reference(j)
        self._err = err = tuple(r - x for r, x in zip(ref, c, strict=True))
        lim = self.following_error_limit_counts
        if lim is not None and not self.tripped:
            run = self._over
            for i in range(N_AXES):
                run[i] = run[i] + 1 if abs(err[i]) > lim[i] else 0
            over = [
                Fault(tick, "axis", AXES[i], "following_error",
                      (("following_error_counts", str(err[i])), ("limit_counts", str(lim[i]))))
                for i in range(N_AXES) if run[i] >= self.following_error_samples
            ]
            if over:
                self._trip(over)
        if self.tripped:   # safe state: zero speed command, servo to be disabled
            self._w_d = w_d = [0.0] * N_AXES
            codes = (0,) * N_AXES
            cmd = SpeedCommand(tick=tick, da_code=codes, volts=self.da.volts(codes), enabled=False)  # type: ignore[arg-type]
        else:
            rpc = self._rad_per_count
            self._w_d = w_d = self.pi.step_list([err[i] * rpc[i] for i in range(N_AXES)])
            codes = self.da.codes(w_d)
            cmd = SpeedCommand(tick=tick, da_code=codes, volts=self.da.volts(codes))  # type: ignore[arg-type]
        self._cmd = cmd
        self._last_tick = tick
        return cmd

    # ------------------------------------------------------------------ outputs

    @property
    def reference_counts(self) -> tuple[int, ...]:
        """Interpolated target r of the last sample (counts)."""
        return self._ref

    @property
    def following_error_counts(self) -> tuple[int, ...]:
        """r - counts of the last sample, per axis (counts)."""
        return self._err

    @property
    def speed_demand_rad_s(self) -> tuple[float, ...]:
        """w_d of the last sample before the D/A (rad/s motor, limited to +-w_max)."""
        return tuple(self._w_d)

    @property
    def last_command(self) -> SpeedCommand | None:
        return self._cmd

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics."""
        codes = self._cmd.da_code if self._cmd is not None else (0,) * N_AXES
        sat = [AXES[i] for i, s in enumerate(self.da.saturated(codes)) if s and self._cmd is not None]
        return {
            "tick": str(self._last_tick if self._last_tick is not None else -1),
            "setpoint_tick": str(self._sp_tick if self._sp_tick is not None else -1),
            "setpoint_counts": ", ".join(str(x) for x in self._sp) if self._sp else "none",
            "reference_counts": ", ".join(str(x) for x in self._ref),
            "following_error_counts": ", ".join(str(x) for x in self._err),
            "speed_demand_rad_s": ", ".join(f"{w:.6g}" for w in self._w_d),
            "da_code": ", ".join(str(x) for x in codes),
            "da_saturated_axes": ",".join(sat) or "none",
            **self.fault_status(),
        }
