"""Axis controller (Section III.2): linear interpolation, PI position loop (Eq. 17), D/A.

The block's law is :mod:`scara_axis.kernel` (compiled, one call per 1.6 ms sample); this class is
its Python face: it validates the inputs, keeps the parameter and state records, and turns the
state into records (SpeedCommand), diagnostics and faults.

Protection (docs/faults.md): when |e_k| of an axis exceeds
``protection.following_error_limit_counts`` on ``protection.following_error_samples`` consecutive
samples (the lag-monitoring filter time) the controller trips (one ``following_error`` Fault per
axis over the limit, in ``faults``): from that sample on it outputs code 0 (0 V) on every axis with
``SpeedCommand.enabled = False``, which disables the servo driver (its drive-enable input).

On a linear piece of the plan r equals theta_d(t_k + 1.6 ms); r_k reaches S_n at j = 9. S_{-1}
(the start of the first interpolation) is ``start_counts`` when given, otherwise the encoder
counts of the first tick stepped (the robot is at rest at its start position), so the first
16 ms ramp from where the robot is to setpoint 0 (the plan at t = 16 ms).

================= ================================================ ==========
counts            encoder counts (4 ints) of Sensors(k)             input
setpoint          Setpoint S_n, required when k % 80 == 0           input
SpeedCommand      D/A codes and volts (4), drive enable             output
================= ================================================ ==========
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scara_common.converters import SpeedCommandDA
from scara_common.faults import Fault, KernelFaults, fault_values
from scara_common.graph import AXIS as SCHEDULE
from scara_common.params import N_AXES, RobotParams
from scara_common.records import TOPIC_SPEED_COMMAND, Setpoint, SpeedCommand
from scara_common.timebase import MAIN_TICKS, POSITION_TICKS

from scara_axis import kernel

__all__ = ["AxisController", "SCHEDULE"]



def _ints(counts: Sequence[int], what: str) -> tuple[int, ...]:
    c = tuple(counts)
    if len(c) != N_AXES or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in c):
        raise ValueError(f"{what} must be {N_AXES} integers, got {counts!r}")
    return tuple(int(x) for x in c)


class AxisController(KernelFaults):
    """Four-axis position controller: ten interpolated points per setpoint, PI, D/A."""

    UNIT = "axis"
    SCHEDULE = SCHEDULE

    def __init__(self, params: RobotParams, *, start_counts: Sequence[int] | None = None) -> None:
        self.params = params
        self.kparams = kernel.make_params(params)
        self.period_ticks = POSITION_TICKS
        self.main_ticks = MAIN_TICKS
        self.points = MAIN_TICKS // POSITION_TICKS   # 10
        self.da = SpeedCommandDA(params)
        self.w_max = self.da.w_max
        pr = params.protection
        self.following_error_limit_counts = None if pr is None else tuple(pr.following_error_limit_counts)
        self.following_error_samples = 1 if pr is None else pr.following_error_samples
        self.start_counts = None if start_counts is None else _ints(start_counts, "start_counts")
        self._counts = np.zeros(N_AXES, np.int64)
        self._sp = np.zeros(N_AXES, np.int64)
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first tick."""
        self.state = kernel.new_state(self.start_counts)
        self._reset_faults()

    def _kernel_tripped(self) -> bool:
        return bool(self.state[0]["tripped"])

    def kernel_faults(self) -> list[Fault]:
        return kernel.trip_faults(self.kparams, self.state)

    # ------------------------------------------------------------------ step

    def step(self, tick: int, counts: Sequence[int], setpoint: Setpoint | None) -> SpeedCommand:
        """One 1.6 ms sample at ``tick`` (tick % 8 == 0)."""
        s = self.state[0]
        last = int(s["last_tick"])
        if tick % self.period_ticks:
            raise ValueError(f"axis controller runs at ticks that are multiples of {self.period_ticks}, got {tick}")
        if last >= 0 and tick != last + self.period_ticks:
            raise ValueError(f"axis controller ticks must be consecutive samples: got {tick} after {last}")
        self._counts[:] = _ints(counts, "counts")
        period_tick = tick - tick % self.main_ticks
        if tick % self.main_ticks == 0:
            if setpoint is None:
                raise ValueError(f"tick {tick}: a new position setpoint is required every {self.main_ticks} ticks")
            if setpoint.tick != tick:
                raise ValueError(f"tick {tick}: setpoint is stamped {setpoint.tick}")
            self._sp[:] = _ints(setpoint.counts, "setpoint counts")
        else:
            if not s["have_sp"] or s["sp_tick"] != period_tick:
                raise ValueError(f"tick {tick}: no setpoint for the period starting at tick {period_tick}")
            if setpoint is not None and (setpoint.tick != period_tick or tuple(setpoint.counts) != tuple(s["sp"])):
                raise ValueError(f"tick {tick}: setpoint stamped {setpoint.tick} differs from the one held")
        r = kernel.step(self.kparams, self.state, tick, self._counts, int(tick % self.main_ticks == 0), self._sp)
        if r < 0:
            raise ValueError(f"axis position error of axis {-1 - r} is not finite at tick {tick}")
        return self.last_command  # type: ignore[return-value]

    def io(self, tick: int, inputs: dict[str, object]) -> list[tuple[str, object]]:
        """The block on its schedule: the speed command of ``tick`` from the encoder counts of ``tick`` and
        the setpoint of the period."""
        sp = inputs["setpoint"]
        return [(TOPIC_SPEED_COMMAND, self.step(tick, inputs["encoder"].counts, sp))]  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ outputs

    @property
    def reference_counts(self) -> tuple[int, ...]:
        """Interpolated target r of the last sample (counts)."""
        return tuple(self.state[0]["ref"].tolist())

    @property
    def following_error_counts(self) -> tuple[int, ...]:
        """r - counts of the last sample, per axis (counts)."""
        return tuple(self.state[0]["err"].tolist())

    @property
    def speed_demand_rad_s(self) -> tuple[float, ...]:
        """w_d of the last sample before the D/A (rad/s motor, limited to +-w_max)."""
        return tuple(self.state[0]["w_d"].tolist())

    @property
    def last_command(self) -> SpeedCommand | None:
        s = self.state[0]
        if not s["have_cmd"]:
            return None
        return SpeedCommand(int(s["last_tick"]), tuple(s["da"].tolist()), tuple(s["volts"].tolist()),  # type: ignore[arg-type]
                            bool(s["enabled"]))

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics."""
        return {**kernel.status(self.kparams, self.state), **self.fault_status()}

    def status_of(self, state: np.ndarray) -> dict[str, str]:
        """:meth:`status` of another state record of this controller (its own trips only)."""
        return {**kernel.status(self.kparams, state), **fault_values(kernel.trip_faults(self.kparams, state), None)}
