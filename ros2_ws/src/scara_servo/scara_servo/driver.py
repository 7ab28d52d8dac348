"""Servo driver (Section III.3): A/D, pulse-count speed, PI speed loop, PI current loop, PWM.

The block's law is :mod:`scara_servo.kernel` (compiled, run once per 0.2 ms tick); this class is
its Python face: it validates inputs, keeps the parameter and state records, and turns the state
into records (PwmSchedule), diagnostics (``status()``) and faults.

Protections (docs/faults.md), every tick on the sensed current I (A/D) of each motor:

- overcurrent: |I| > ``protection.overcurrent_A`` trips at once;
- I^2t: first-order winding model tau dX/dt = I^2 - X (X in A^2, forward Euler over T3),
  trips when X > I_rated^2 (Table 3 rated current), i.e. when the equivalent current
  sqrt(X) exceeds the rated current; from X = 0 at a constant I the trip comes after
  t = -tau ln(1 - (I_rated / I)^2).

A trip (one Fault per motor over its limit, in ``faults``), a speed command with ``enabled``
False (the axis controller tripped: the drive-enable input) or :meth:`ServoDriver.disable` puts
the driver in its safe state: PWM off (every bridge of every motor in freewheel, state 0, from
then on; the motors brake dynamically through the shorted armature), speed and current loops
stopped (I_d = V_d = 0, integrators cleared). Latched until :meth:`reset`.

I_d is held between speed samples. The counts of the first speed sample's window are
``start_counts`` (constructor) or, if not given, the counts of the first tick stepped.

========================= ================================== ==========
sensors                   Sensors(k): counts, current codes   input
speed_command             SpeedCommand (volts, enable), the   input
                          one of tick 8 floor(k/8), or None
PwmSchedule               switching command of the period     output
current_command_A         I_d (4,) A                          diagnostic
speed_rad_s               pulse-count speed (4,) rad/s motor  diagnostic
speed_command_rad_s       A/D speed command (4,) rad/s motor  diagnostic
voltage_command_V, duty   V_d (4,) V, V_d / DCV               diagnostic
========================= ================================== ==========
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from scara_common.faults import INACTIVE, Fault, KernelFaults, fault_values
from scara_common.graph import SERVO as SCHEDULE
from scara_common.params import AXES, N_AXES, RobotParams
from scara_common.records import (
    TOPIC_CURRENT_COMMAND,
    TOPIC_PWM,
    PwmSchedule,
    Sensors,
    SpeedCommand,
)
from scara_common.timebase import CURRENT_TICKS, SPEED_TICKS

from scara_servo import kernel
from scara_servo.pwm import schedule_record

__all__ = ["ServoDriver", "SCHEDULE"]



@numba.njit(cache=True)
def _stop(sa, tick, trip):  # pragma: no cover - compiled
    """Latch an external trip (``trip``) or disable, at ``tick``: loops stopped, PWM off from the next step."""
    s = sa[0]
    if trip:
        if s.tripped == 0:
            s.tripped = 1
            s.external_trip = 1
            s.trip_tick = tick
    elif s.disabled == 0:
        s.disabled = 1
        s.disabled_tick = tick
    kernel._off(s)


class _PIView:
    """Read-only view of one PI loop of the state record (``integrator``, ``saturated``)."""

    def __init__(self, state: np.ndarray, prefix: str) -> None:
        self._s, self._p = state, prefix

    @property
    def integrator(self) -> np.ndarray:
        return self._s[0][self._p + "_x"].copy()

    @property
    def saturated(self) -> tuple[bool, ...]:
        return tuple(bool(v) for v in self._s[0][self._p + "_sat"])


class ServoDriver(KernelFaults):
    """The four-axis servo driver; :meth:`step` is called once per tick, ticks consecutive."""

    UNIT = "servo"
    SCHEDULE = SCHEDULE
    PERIOD_TICKS = CURRENT_TICKS

    def __init__(self, params: RobotParams, *, start_counts: Sequence[int] | None = None,
                 speed_anti_windup: bool = True) -> None:
        self.params = params
        self.kparams = kernel.make_params(params, speed_anti_windup=speed_anti_windup)
        p = self.kparams[0]
        self.speed_ticks = SPEED_TICKS
        self.bus_voltage_V = float(p["dcv"])
        self.current_limit_A = tuple(params.drive.current_limit_A)
        self.speed_lsb_rad_s = p["speed_per_count"].copy()
        pr = params.protection
        self.overcurrent_A = None if pr is None else tuple(pr.overcurrent_A)
        self.thermal_time_constant_s = None if pr is None else tuple(pr.thermal_time_constant_s)
        self.rated_current_A = tuple(m.rated_current_A for m in params.motors)
        self._start_counts = None if start_counts is None else self._check_counts(start_counts, "start_counts")
        self._counts = np.zeros(N_AXES, np.int64)
        self._codes = np.zeros(N_AXES, np.int64)
        self._volts = np.zeros(N_AXES)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to the state before the first tick."""
        self.state = kernel.new_state(self._start_counts)
        self._last = -1    # mirror of the state's last tick (read every step)
        self._st = self.state[0]
        self.speed_pi = _PIView(self.state, "sp")
        self.current_pi = _PIView(self.state, "cu")
        self._reset_faults()

    def _kernel_tripped(self) -> bool:
        return bool(self.state[0]["tripped"])

    def kernel_faults(self) -> list[Fault]:
        return kernel.trip_faults(self.params, self.kparams, self.state)

    def disable(self, fault: Fault | None = None) -> None:
        """Safe state from outside (axis trip, watchdog): PWM off from the next :meth:`step` on.

        A ``fault`` of unit "servo" (e.g. the servo node's watchdog) is recorded in ``faults`` and
        trips the driver; any other fault is kept as ``disabled_by``; without one ``disabled_by`` is
        a "disabled" record stamped with the next tick.
        """
        s = self.state[0]
        nxt = int(s["last_tick"]) + 1
        if fault is not None and fault.unit == self.UNIT:
            if not self.tripped:
                self._external_trip(fault)
            _stop(self.state, fault.tick, True)
        else:
            if self.disabled_by is None:
                self._external_disable(fault)
            _stop(self.state, nxt, False)

    def _disabled_fault(self) -> Fault | None:
        return _disabled(self.state)

    # ------------------------------------------------------------------ lifecycle, fault reset

    def inhibit(self) -> None:
        """Bridges off without a fault (the node deactivated): PWM off from the next :meth:`step`, the
        state kept (counts, I^2t, tick; the loops restart from zero), until :meth:`release`. Nothing
        to do in the safe state (the bridges are off already)."""
        if not self.safe_state:
            nxt = int(self.state[0]["last_tick"]) + 1
            self._external_disable(Fault(nxt, self.UNIT, None, INACTIVE))
            _stop(self.state, nxt, False)

    def release(self) -> None:
        """End of :meth:`inhibit` (the node activated again): PWM from the next step on."""
        d = self._disabler
        if d is not None and d.kind == INACTIVE:
            self._disabler = None
            self.state[0]["disabled"] = 0

    def trip_cause(self) -> str | None:
        """Why the latched kernel trip cannot be cleared now (its cause is still there), else None:
        every sensed current within the overcurrent limit, every I^2t load below the trip level."""
        s, p = self.state[0], self.kparams[0]
        if not s["tripped"] or s["external_trip"]:
            return None
        over = [i for i in range(N_AXES) if abs(s["i_meas"][i]) > p["overcurrent_A"][i]]
        hot = [i for i in range(N_AXES) if s["i2t"][i] >= p["i2t_trip"][i]]
        if over:
            return f"current still over the overcurrent limit on axis {', '.join(AXES[i] for i in over)}"
        if hot:
            loads = ", ".join(f"{AXES[i]} {s['i2t'][i] / p['i2t_trip'][i]:.3g}" for i in hot)
            return f"I^2t load still at or above the trip level (1.0): {loads}"
        return None

    def clear_trip(self) -> list[Fault]:
        """Clear the latched trip (CiA 402 fault reset): the loops restart from zero, PWM from the next
        step on (unless disabled or inhibited). Returns the faults cleared."""
        cleared = list(self.faults)
        s = self.state[0]
        s["tripped"] = 0
        s["external_trip"] = 0
        s["trip_kind"][:] = 0
        s["trip_value"][:] = 0
        self._external = None
        self._latched = None
        return cleared

    @staticmethod
    def _check_counts(counts: Sequence[int], what: str) -> tuple[int, ...]:
        c = tuple(counts)
        if len(c) != N_AXES or not all(isinstance(x, int) and not isinstance(x, bool) for x in c):
            raise ValueError(f"{what} must be {N_AXES} Python ints, got {counts!r}")
        return c

    # ------------------------------------------------------------------ step

    def step(self, tick: int, sensors: Sensors,
             speed_command: SpeedCommand | Sequence[float] | np.ndarray | None) -> PwmSchedule:
        """One 0.2 ms tick: speed loop if tick % 5 == 0, current loop and PWM always.

        ``speed_command``: the axis controller's command in force (a SpeedCommand: volts and drive
        enable; or bare volts, enabled), or None to hold the last one.
        """
        last = self._last
        if last >= 0 and tick != last + 1:
            raise ValueError(f"servo driver ticks must be consecutive: got {tick} after {last}")
        if sensors.tick != tick:
            raise ValueError(f"sensors are of tick {sensors.tick}, stepping tick {tick}")
        if len(sensors.counts) != N_AXES or len(sensors.current_adc) != N_AXES:
            raise ValueError(f"sensors must carry {N_AXES} counts and {N_AXES} current codes")
        self._counts[:] = sensors.counts
        self._codes[:] = sensors.current_adc
        have, enabled = 0, 1
        if speed_command is not None:
            volts = speed_command.volts if isinstance(speed_command, SpeedCommand) else speed_command
            self._volts[:] = volts
            if len(volts) != N_AXES or not np.isfinite(self._volts).all():
                raise ValueError(f"speed command must be {N_AXES} finite voltages, got {volts!r}")
            have = 1
            enabled = 0 if isinstance(speed_command, SpeedCommand) and not speed_command.enabled else 1
        r = kernel.step(self.kparams, self.state, tick, self._counts, self._codes, have, self._volts, enabled)
        self._last = tick
        if r < 0:
            raise ValueError(f"servo loop error of axis {-1 - r} is not finite at tick {tick}")
        return self.last_schedule  # type: ignore[return-value]

    def io(self, tick: int, inputs: dict[str, object]) -> list[tuple[str, object]]:
        """The block on its schedule: /scara/current_command (speed samples) and /scara/pwm of ``tick``."""
        sched = self.step(tick, inputs["sensors"], inputs.get("speed_command"))  # type: ignore[arg-type]
        if tick % SPEED_TICKS == 0:
            return [(TOPIC_CURRENT_COMMAND, (tick, self.speed_rad_s, self.current_command_A)), (TOPIC_PWM, sched)]
        return [(TOPIC_PWM, sched)]

    # ------------------------------------------------------------------ outputs

    def _arr(self, name: str) -> np.ndarray:
        return self.state[0][name].copy()

    @property
    def current_command_A(self) -> np.ndarray:
        """I_d (A) of the last speed sample, shape (4,)."""
        return self._arr("i_d")

    @property
    def speed_rad_s(self) -> np.ndarray:
        """Pulse-count motor speed (rad/s) of the last speed sample, shape (4,)."""
        return self._arr("w_meas")

    @property
    def speed_command_rad_s(self) -> np.ndarray:
        """A/D speed command w_cmd (rad/s motor) of the last speed sample, shape (4,)."""
        return self._arr("w_cmd")

    @property
    def current_A(self) -> np.ndarray:
        """Current A/D reading (A) of the last tick, shape (4,)."""
        return self._arr("i_meas")

    @property
    def voltage_command_V(self) -> np.ndarray:
        """V_d (V) of the last tick, shape (4,)."""
        return self._arr("v_d")

    @property
    def duty(self) -> np.ndarray:
        """V_d / DCV of the last tick (before the PWM duty limit), shape (4,)."""
        return self._arr("duty")

    @property
    def last_schedule(self) -> PwmSchedule | None:
        if self._last < 0:
            return None
        s = self._st
        return schedule_record(self._last, int(s["nfti"]), s["starts"], s["codes"], s["pwm_duty"])

    @property
    def i2t_load(self) -> np.ndarray:
        """X / I_rated^2 per motor (1.0 = trip level), shape (4,)."""
        return self.state[0]["i2t"] / self.kparams[0]["i2t_trip"]

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics."""
        return {**kernel.status(self.kparams, self.state), **self.fault_status()}

    def status_of(self, state: np.ndarray) -> dict[str, str]:
        """:meth:`status` of another state record of this driver (a snapshot of its own state: the
        trips and disables latched in it; an external one is reported with the Fault it came with)."""
        s = state[0]
        if s["tripped"] and s["external_trip"] and self._external is not None:
            faults = [self._external]
        else:
            faults = kernel.trip_faults(self.params, self.kparams, state)
        disabled = self._disabler if s["disabled"] and self._disabler is not None else _disabled(state)
        return {**kernel.status(self.kparams, state), **fault_values(faults, disabled)}


def _disabled(state: np.ndarray) -> Fault | None:
    """The disable the kernel latched (the drive-enable input went off), as a Fault."""
    s = state[0]
    return Fault(int(s["disabled_tick"]), "servo", None, "disabled") if s["disabled"] else None
