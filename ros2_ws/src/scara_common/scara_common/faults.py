"""Uniform fault interface of the cores (protections, docs/faults.md). ROS-free.

A protection that trips appends one :class:`Fault` to its core's ``faults`` list (once per
trip: trips are latched until ``reset()``) and puts the core in its safe state:

============ ============================== ==================================================
unit         protections                    safe state
============ ============================== ==================================================
``main``     soft_limit (commanded and      holds its last setpoint (stop)
             measured joint position)
``axis``     following_error                zero speed command from then on; the composer
                                            disables the servo (``ServoDriver.disable``)
``servo``    overcurrent, i2t, watchdog,    PWM off: every bridge freewheels (state 0) on
             deadline (node, real time)     every motor (dynamic braking through the low side)
``plant``    watchdog, deadline (node)      PWM off (``Plant.trip``): bridges freewheel
============ ============================== ==================================================

A trip is cleared by ``clear_trip()`` (the nodes' ``~/reset_fault``, docs/faults.md "Fault reset")
once its cause is gone. A block whose managed node is inactive (its bridges off without a fault)
carries a disable of kind :data:`INACTIVE`: ``state`` "inactive", level OK.

``status()`` of a core merges :meth:`KernelFaults.fault_status`: ``level`` (0 OK, 2 ERROR; the
wire's ``status_from_mapping`` turns it into the DiagnosticStatus level), ``message``, ``state``
and every fault as ``fault[i].<field>`` strings, which :func:`faults_from_status` parses back
(summary.json is written from the bag alone).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_common.params import AXES, N_AXES, RobotParams
from scara_common.records import PwmSchedule
from scara_common.timebase import tick_s

__all__ = [
    "UNITS",
    "KINDS",
    "LEVEL_OK",
    "LEVEL_ERROR",
    "INACTIVE",
    "Fault",
    "KernelFaults",
    "fault_values",
    "Watchdog",
    "check_soft_limits",
    "soft_limits",
    "soft_limit_violation",
    "format_joint",
    "pwm_off_schedule",
    "faults_from_status",
]

UNITS = ("main", "axis", "servo", "plant")
KINDS = ("following_error", "overcurrent", "i2t", "soft_limit", "watchdog", "deadline")
LEVEL_OK, LEVEL_ERROR = 0, 2   # diagnostic_msgs/DiagnosticStatus OK, ERROR
#: the ``kind`` of the disable a block's lifecycle deactivation puts it in (bridges off, no fault)
INACTIVE = "inactive"


@dataclass(frozen=True)
class Fault:
    """One protection trip at ``tick`` (0.2 ms ticks) of ``unit``, on ``axis`` ("A".."W") or None.

    ``values``: (name, value with unit) string pairs, measured value first, then the limit,
    e.g. ``(("following_error_counts", "11205"), ("limit_counts", "11200"))``.
    """

    tick: int
    unit: str
    axis: str | None
    kind: str
    values: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.tick, bool) or not isinstance(self.tick, int):
            raise ValueError(f"fault tick must be an int, got {self.tick!r}")
        if self.unit not in UNITS:
            raise ValueError(f"fault unit must be one of {UNITS}, got {self.unit!r}")
        if self.axis is not None and self.axis not in AXES:
            raise ValueError(f"fault axis must be one of {AXES} or None, got {self.axis!r}")
        if not isinstance(self.kind, str) or not self.kind:
            raise ValueError(f"fault kind must be a non-empty string, got {self.kind!r}")
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in self.values):
            raise ValueError(f"fault values must be (str, str) pairs, got {self.values!r}")

    @property
    def time_s(self) -> float:
        """Simulated time of the trip (s), from the tick."""
        return tick_s(self.tick)

    @property
    def message(self) -> str:
        """One line: ``servo A overcurrent at 1.2346 s: current_A=20.1, limit_A=20``."""
        where = f"{self.unit} {self.axis}" if self.axis else self.unit
        vals = ", ".join(f"{k}={v}" for k, v in self.values)
        return f"{where} {self.kind} at {self.time_s:.6g} s" + (f": {vals}" if vals else "")

    def to_dict(self) -> dict[str, Any]:
        """summary.json ``faults`` entry (JSON types only)."""
        return {
            "tick": self.tick,
            "time_s": self.time_s,
            "unit": self.unit,
            "axis": self.axis,
            "kind": self.kind,
            "values": dict(self.values),
            "message": self.message,
        }


def fault_values(faults: Sequence[Fault], disabled_by: Fault | None) -> dict[str, str]:
    """The fault part of a core's ``status()``: ``level``, ``message``, ``state``, ``faults`` and every
    fault as ``fault[i].<field>`` strings (tripped when ``faults`` is not empty)."""
    if faults:
        state, level, message = "tripped", LEVEL_ERROR, faults[-1].message
    elif disabled_by is not None and disabled_by.kind == INACTIVE:
        state, level, message = INACTIVE, LEVEL_OK, f"bridges off: node inactive since {disabled_by.time_s:.6g} s"
    elif disabled_by is not None:
        state, level, message = "disabled", LEVEL_ERROR, f"disabled by {disabled_by.message}"
    else:
        state, level, message = "ok", LEVEL_OK, ""
    out = {"level": str(level), "message": message, "state": state, "faults": str(len(faults))}
    for i, f in enumerate(faults):
        p = f"fault[{i}]."
        out[p + "tick"] = str(f.tick)
        out[p + "unit"] = f.unit
        out[p + "axis"] = f.axis or "-"
        out[p + "kind"] = f.kind
        for k, v in f.values:
            out[p + "value." + k] = v
    return out


class KernelFaults:
    """Fault bookkeeping of a core whose protections run in its compiled kernel.

    The kernel latches a trip in its state record; :meth:`kernel_faults` turns that state into
    Fault records (a pure function of parameters and state). A trip or disable from outside (a
    node's watchdog, another unit) carries its own Fault, kept here. ``faults``, ``tripped``,
    ``disabled_by``, ``safe_state`` and ``fault_status()`` follow from them.
    """

    UNIT = ""

    def _reset_faults(self) -> None:
        self._external: Fault | None = None      # external trip (unit == UNIT)
        self._disabler: Fault | None = None      # external disable (another unit's fault)
        self._latched: list[Fault] | None = None

    def kernel_faults(self) -> list[Fault]:
        """The faults of the trip latched in the kernel state ([] if none)."""
        return []

    def _disabled_fault(self) -> Fault | None:
        """A disable the kernel latched itself (e.g. the servo's drive-enable input), as a Fault."""
        return None

    def _external_trip(self, fault: Fault) -> None:
        if not self.faults:
            self._external = fault

    def _external_disable(self, fault: Fault | None) -> None:
        self._disabler = fault

    def fault_mark(self) -> tuple[int, bool]:
        """(number of faults, disabled): what scara_common.schedule.FaultMark watches, cheaply (the
        kernel's latch flag is read before any Fault is built)."""
        if self._latched is None and self._external is None and not self._kernel_tripped():
            return 0, self.disabled_by is not None
        return len(self.faults), self.disabled_by is not None

    def _kernel_tripped(self) -> bool:
        """Has the kernel latched a trip? (default: ask for the faults)."""
        return bool(self.kernel_faults())

    @property
    def faults(self) -> list[Fault]:
        """Faults of the (latched) trip, one per axis over its limit; [] before any trip."""
        if self._latched is None:
            found = self.kernel_faults()
            if found:
                self._latched = found
            elif self._external is not None:
                self._latched = [self._external]
            else:
                return []
        return self._latched

    @property
    def tripped(self) -> bool:
        return bool(self.faults)

    @property
    def disabled_by(self) -> Fault | None:
        return self._disabler if self._disabler is not None else self._disabled_fault()

    @property
    def safe_state(self) -> bool:
        """True once tripped or disabled from outside: the core is in its safe state."""
        return self.tripped or self.disabled_by is not None

    def fault_status(self) -> dict[str, str]:
        """``level``, ``message``, ``state``, ``faults`` and ``fault[i].*`` for ``status()``."""
        return fault_values(self.faults, self.disabled_by)


def faults_from_status(values: Mapping[str, str] | Sequence[tuple[str, str]]) -> list[Fault]:
    """The faults of a ``status()`` mapping (or a DiagnosticStatus's key/value pairs), in order."""
    items = list(values.items()) if isinstance(values, Mapping) else list(values)
    rows: dict[int, dict[str, Any]] = {}
    for k, v in items:
        if not k.startswith("fault["):
            continue
        idx, _, rest = k[len("fault["):].partition("].")
        row = rows.setdefault(int(idx), {"values": []})
        if rest.startswith("value."):
            row["values"].append((rest[len("value."):], v))
        else:
            row[rest] = v
    return [
        Fault(int(r["tick"]), r["unit"], None if r["axis"] == "-" else r["axis"], r["kind"], tuple(r["values"]))
        for _, r in sorted(rows.items())
    ]


# --------------------------------------------------------------------------- safe state


def pwm_off_schedule(tick: int) -> PwmSchedule:
    """The PWM-off schedule of the period at ``tick``: one interval, every bridge in freewheel (0).

    With the bridge freewheeling through its low side the armature is shorted: the back emf
    drives a braking current -K_b w / R (dynamic braking) that decays with the motion.
    """
    return PwmSchedule(tick=tick, starts_ns=(0,), states=((0,) * N_AXES,), duty=(0.0,) * N_AXES)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- soft limits


def soft_limits(params: RobotParams) -> tuple[tuple[float, float], ...]:
    """Per joint (lower, upper) trip limits: Table 1 range widened by ``protection.soft_limit_margin``."""
    pr = params.protection
    if pr is None:
        raise ValueError("the robot parameters carry no protection section (load them with load_robot)")
    return tuple((j.lower - m, j.upper + m) for j, m in zip(params.joints, pr.soft_limit_margin, strict=True))


def format_joint(params: RobotParams, i: int, v: float) -> str:
    """A joint value for a fault message: ``"12.3 deg"`` (rad in), ``"4.5 mm"`` for Z (m in)."""
    return f"{v * 1e3:.6g} mm" if params.joints[i].prismatic else f"{math.degrees(v):.6g} deg"


def soft_limit_violation(q, lo, hi):  # noqa: ANN001, ANN201 - numba-compatible (scara_main.kernel compiles it)
    """(axis, limit) of the first joint of ``q`` outside [lo, hi] or not finite, else (-1, 0.0).

    The limit is the one passed (the lower one only when q is below it; NaN reports the upper).
    """
    for i in range(4):
        v = q[i]
        if math.isfinite(v) and lo[i] <= v <= hi[i]:
            continue
        return i, (hi[i] if not (v < lo[i]) else lo[i])
    return -1, 0.0


def check_soft_limits(
    params: RobotParams, q: Sequence[float] | np.ndarray, tick: int = 0, *, what: str = "measured"
) -> Fault | None:
    """A ``main`` soft_limit :class:`Fault` for the first joint of ``q`` (rad; Z m) outside its soft
    limits (or not finite), else None. ``what``: "measured" or "commanded" (the value's name)."""
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (N_AXES,):
        raise ValueError(f"q must be {N_AXES} joint values, got {q!r}")
    lim = soft_limits(params)
    i, limit = soft_limit_violation([float(v) for v in arr], [lo for lo, _ in lim], [hi for _, hi in lim])
    if i < 0:
        return None
    return Fault(int(tick), "main", AXES[i], "soft_limit",
                 ((f"{what}_position", format_joint(params, i, float(arr[i]))),
                  ("limit", format_joint(params, i, float(limit)))))


# --------------------------------------------------------------------------- watchdog


class Watchdog:
    """Missing-input detector on the tick grid (servo node: speed commands; plant node: PWM).

    :meth:`kick` when an input arrives; :meth:`check` at every tick the unit steps. The watchdog
    expires when ``tick - last_kick > timeout_ticks`` (the reference before the first kick is
    ``start_tick``); :meth:`check` returns a ``watchdog`` :class:`Fault` the first time, then None
    (latched until :meth:`reset`).
    """

    def __init__(self, timeout_ticks: int, unit: str, *, what: str = "input", start_tick: int = 0) -> None:
        if isinstance(timeout_ticks, bool) or not isinstance(timeout_ticks, int) or timeout_ticks <= 0:
            raise ValueError(f"timeout_ticks must be a positive int, got {timeout_ticks!r}")
        if unit not in UNITS:
            raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
        self.timeout_ticks = timeout_ticks
        self.unit = unit
        self.what = what
        self.start_tick = int(start_tick)
        self.reset()

    def reset(self) -> None:
        self.last_kick = self.start_tick
        self.expired = False

    def kick(self, tick: int) -> None:
        """An input stamped ``tick`` arrived."""
        if tick > self.last_kick:
            self.last_kick = int(tick)

    def check(self, tick: int) -> Fault | None:
        """The watchdog fault at ``tick`` if it expires now, else None."""
        if self.expired or tick - self.last_kick <= self.timeout_ticks:
            return None
        self.expired = True
        return Fault(
            int(tick), self.unit, None, "watchdog",
            ((f"ticks_since_{self.what.replace(' ', '_')}", str(tick - self.last_kick)),
             ("timeout_ticks", str(self.timeout_ticks))),
        )
