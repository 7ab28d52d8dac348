"""Servo driver (Section III.3): A/D, pulse-count speed, PI speed loop, PI current loop, PWM.

Runs every 0.2 ms tick k (docs/architecture.md, update order steps 4-5):

- speed loop, k % 5 == 0 (T2 = 1.0 ms):
  w_cmd = A/D(latest speed-command voltage) (rad/s motor; 0 V before the first command);
  w_meas = (counts(k) - counts(k-5)) * 2 pi / (CPR * T2) (pulse count; resolution 2 pi / (CPR T2));
  I_d = PI_speed(w_cmd - w_meas), limited to +-current_limit_A with anti-windup;
- current loop, every tick (T3 = 0.2 ms):
  I = code * I_fs / 2^(bits-1) (current A/D of Sensors(k));
  V_d = PI_current(I_d - I), limited to +-DCV with anti-windup; duty = V_d / DCV;
  PWM generator -> PwmSchedule of [t_k, t_k+1).

Protections (docs/faults.md), every tick on the sensed current I (A/D) of each motor:

- overcurrent: |I| > ``protection.overcurrent_A`` trips at once;
- I^2t: first-order winding model tau dX/dt = I^2 - X (X in A^2, forward Euler over T3),
  trips when X > I_rated^2 (Table 3 rated current), i.e. when the equivalent current
  sqrt(X) exceeds the rated current; from X = 0 at a constant I the trip comes after
  t = -tau ln(1 - (I_rated / I)^2).

A trip (one Fault per motor over its limit, in ``faults``) or :meth:`ServoDriver.disable` puts the
driver in its safe state: PWM off (every bridge of every motor in freewheel, state 0, from then on;
the motors brake dynamically through the shorted armature), speed and current loops stopped
(I_d = V_d = 0, integrators cleared). Latched until :meth:`reset`.

I_d is held between speed samples. The counts of the first speed sample's window are
``start_counts`` (constructor) or, if not given, the counts of the first tick stepped.

========================= ================================== ==========
sensors                   Sensors(k): counts, current codes   input
speed_command_V           (4,) V, held analog command or None input
PwmSchedule               switching command of the period     output
current_command_A         I_d (4,) A                          diagnostic
speed_rad_s               pulse-count speed (4,) rad/s motor  diagnostic
speed_command_rad_s       A/D speed command (4,) rad/s motor  diagnostic
voltage_command_V, duty   V_d (4,) V, V_d / DCV               diagnostic
========================= ================================== ==========
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scara_common.converters import SpeedCommandAD, current_adc
from scara_common.faults import Fault, FaultLatch, pwm_off_schedule
from scara_common.params import AXES, N_AXES, RobotParams
from scara_common.pi import PI
from scara_common.records import PwmSchedule, Sensors

from scara_servo.pwm import PwmGenerator

__all__ = ["ServoDriver"]


def _fmt(values: Sequence[float]) -> str:
    return ", ".join(f"{v:.6g}" for v in values)


class ServoDriver(FaultLatch):
    """The four-axis servo driver; :meth:`step` is called once per tick, ticks consecutive."""

    PERIOD_TICKS = 1
    UNIT = "servo"

    def __init__(self, params: RobotParams, *, start_counts: Sequence[int] | None = None) -> None:
        t = params.timing
        d = params.drive
        g = params.gains
        self.params = params
        self.speed_ticks = t.speed_ticks
        self.speed_period_s = t.speed_ticks * t.tick_ns * 1e-9
        self.current_period_s = t.current_ticks * t.tick_ns * 1e-9
        self.bus_voltage_V = d.bus_voltage_V
        self.current_limit_A = tuple(d.current_limit_A)
        self.ad = SpeedCommandAD(params)
        self.current_adc = current_adc(params)
        self.pwm = PwmGenerator(params)
        self.speed_pi = PI(g.speed_kp, g.speed_ki, self.speed_period_s, self.current_limit_A)
        self.current_pi = PI(g.current_kp, g.current_ki, self.current_period_s, d.bus_voltage_V)
        # rad/s per count of difference over one speed period: 2 pi / (CPR * T2)
        self._speed_per_count = tuple(2.0 * math.pi / (m.counts_per_rev * self.speed_period_s) for m in params.motors)
        self.speed_lsb_rad_s = np.array(self._speed_per_count)
        self._start_counts = None if start_counts is None else self._check_counts(start_counts, "start_counts")
        pr = params.protection
        self.overcurrent_A: tuple[float, ...] | None = None if pr is None else tuple(pr.overcurrent_A)
        self.thermal_time_constant_s: tuple[float, ...] | None = (
            None if pr is None else tuple(pr.thermal_time_constant_s)
        )
        self.rated_current_A = tuple(m.rated_current_A for m in params.motors)
        self._i2t_trip = tuple(i * i for i in self.rated_current_A)       # A^2
        self._i2t_k = (
            None if pr is None else tuple(self.current_period_s / tau for tau in pr.thermal_time_constant_s)
        )
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to the state before the first tick."""
        self.speed_pi.reset()
        self.current_pi.reset()
        self._last_tick: int | None = None
        self._prev_counts: tuple[int, ...] | None = self._start_counts
        self._volts = [0.0] * N_AXES
        self._have_command = False
        self._ad_codes: tuple[int, ...] = (0,) * N_AXES
        self._w_cmd = [0.0] * N_AXES
        self._w_meas = [0.0] * N_AXES
        self._i_d = [0.0] * N_AXES
        self._i_meas = [0.0] * N_AXES
        self._v_d = [0.0] * N_AXES
        self._duty = [0.0] * N_AXES
        self._schedule: PwmSchedule | None = None
        self._i2t = [0.0] * N_AXES    # X: low-passed I^2 (A^2)
        self._reset_faults()

    def disable(self, fault: Fault | None = None) -> None:
        """Safe state from outside (axis trip, watchdog): PWM off from the next :meth:`step` on.

        A ``fault`` of unit "servo" (e.g. the servo node's watchdog) is recorded in ``faults`` and
        trips the driver; any other fault is kept as ``disabled_by``; without one (the axis
        controller's ``SpeedCommand.enabled`` went False) ``disabled_by`` is a "disabled" record
        stamped with the next tick.
        """
        if fault is not None and fault.unit == self.UNIT:
            if not self.tripped:
                self._trip([fault])
        elif self.disabled_by is None:
            self.disabled_by = fault if fault is not None else Fault(   # from the next tick on
                self._last_tick + 1 if self._last_tick is not None else 0, "servo", None, "disabled")
        self._off()

    def _off(self) -> None:
        self.speed_pi.reset()
        self.current_pi.reset()
        self._i_d = [0.0] * N_AXES
        self._v_d = [0.0] * N_AXES
        self._duty = [0.0] * N_AXES

    def _protect(self, tick: int, i_meas: list[float]) -> None:
        """Overcurrent and I^2t on the sensed currents of this tick; trips (latched)."""
        oc, k = self.overcurrent_A, self._i2t_k
        if oc is None or k is None:
            return
        x, trip = self._i2t, self._i2t_trip
        over: list[Fault] = []
        for i in range(N_AXES):
            ii = i_meas[i]
            x[i] += (ii * ii - x[i]) * k[i]
            if self.tripped:
                continue
            if abs(ii) > oc[i]:
                over.append(Fault(tick, "servo", AXES[i], "overcurrent",
                                  (("current_A", _fmt([ii])), ("limit_A", _fmt([oc[i]])))))
            elif x[i] > trip[i]:
                over.append(Fault(tick, "servo", AXES[i], "i2t",
                                  (("equivalent_current_A", _fmt([math.sqrt(x[i])])),
                                   ("rated_current_A", _fmt([self.rated_current_A[i]])),
                                   ("thermal_time_constant_s", _fmt([self.thermal_time_constant_s[i]])))))
        if over:
            self._trip(over)
            self._off()

    @staticmethod
    def _check_counts(counts: Sequence[int], what: str) -> tuple[int, ...]:
        c = tuple(counts)
        if len(c) != N_AXES or not all(isinstance(x, int) and not isinstance(x, bool) for x in c):
            raise ValueError(f"{what} must be {N_AXES} Python ints, got {counts!r}")
        return c

    # ------------------------------------------------------------------ step

    def step(self, tick: int, sensors: Sensors, speed_command_V: Sequence[float] | np.ndarray | None) -> PwmSchedule:
        """One 0.2 ms tick: speed loop if tick % 5 == 0, current loop and PWM always."""
        if self._last_tick is not None and tick != self._last_tick + 1:
            raise ValueError(f"servo driver ticks must be consecutive: got {tick} after {self._last_tick}")
        if sensors.tick != tick:
            raise ValueError(f"sensors are of tick {sensors.tick}, stepping tick {tick}")
        counts = sensors.counts
        if len(counts) != N_AXES or len(sensors.current_adc) != N_AXES:
            raise ValueError(f"sensors must carry {N_AXES} counts and {N_AXES} current codes")
        if speed_command_V is not None:
            v = [float(x) for x in speed_command_V]
            if len(v) != N_AXES or not all(math.isfinite(x) for x in v):
                raise ValueError(f"speed command must be {N_AXES} finite voltages, got {speed_command_V!r}")
            self._volts = v
            self._have_command = True
        if self._prev_counts is None:
            self._prev_counts = tuple(counts)

        self._i_meas = i_meas = self.current_adc.values_list(sensors.current_adc)
        self._protect(tick, i_meas)
        if self.safe_state:   # PWM off; speed still measured for diagnostics
            if tick % self.speed_ticks == 0:
                prev, spc = self._prev_counts, self._speed_per_count
                self._w_meas = [(counts[i] - prev[i]) * spc[i] for i in range(N_AXES)]
                self._prev_counts = tuple(counts)
            self._schedule = sched = pwm_off_schedule(tick)
            self._last_tick = tick
            return sched

        if tick % self.speed_ticks == 0:
            self._ad_codes = self.ad.codes(self._volts)
            self._w_cmd = w_cmd = self.ad.speed(self._ad_codes)
            prev, spc = self._prev_counts, self._speed_per_count
            self._w_meas = w_meas = [(counts[i] - prev[i]) * spc[i] for i in range(N_AXES)]
            self._prev_counts = tuple(counts)
            self._i_d = self.speed_pi.step_list([w_cmd[i] - w_meas[i] for i in range(N_AXES)])

        i_d = self._i_d
        self._v_d = v_d = self.current_pi.step_list([i_d[i] - i_meas[i] for i in range(N_AXES)])
        dcv = self.bus_voltage_V
        self._duty = duty = [x / dcv for x in v_d]
        self._schedule = sched = self.pwm.schedule(tick, duty)
        self._last_tick = tick
        return sched

    # ------------------------------------------------------------------ outputs

    @property
    def current_command_A(self) -> np.ndarray:
        """I_d (A) of the last speed sample, shape (4,)."""
        return np.array(self._i_d)

    @property
    def speed_rad_s(self) -> np.ndarray:
        """Pulse-count motor speed (rad/s) of the last speed sample, shape (4,)."""
        return np.array(self._w_meas)

    @property
    def speed_command_rad_s(self) -> np.ndarray:
        """A/D speed command w_cmd (rad/s motor) of the last speed sample, shape (4,)."""
        return np.array(self._w_cmd)

    @property
    def current_A(self) -> np.ndarray:
        """Current A/D reading (A) of the last tick, shape (4,)."""
        return np.array(self._i_meas)

    @property
    def voltage_command_V(self) -> np.ndarray:
        """V_d (V) of the last tick, shape (4,)."""
        return np.array(self._v_d)

    @property
    def duty(self) -> np.ndarray:
        """V_d / DCV of the last tick (before the PWM duty limit), shape (4,)."""
        return np.array(self._duty)

    @property
    def last_schedule(self) -> PwmSchedule | None:
        return self._schedule

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics."""
        sat_i = [AXES[i] for i, s in enumerate(self.speed_pi.saturated) if s]
        sat_v = [AXES[i] for i, s in enumerate(self.current_pi.saturated) if s]
        return {
            "tick": str(self._last_tick if self._last_tick is not None else -1),
            "speed_command_received": "true" if self._have_command else "false",
            "speed_command_ad_code": ", ".join(str(c) for c in self._ad_codes),
            "speed_command_rad_s": _fmt(self._w_cmd),
            "speed_rad_s": _fmt(self._w_meas),
            "current_command_A": _fmt(self._i_d),
            "current_A": _fmt(self._i_meas),
            "voltage_command_V": _fmt(self._v_d),
            "duty": _fmt(self._duty),
            "current_limited_axes": ",".join(sat_i) or "none",
            "voltage_limited_axes": ",".join(sat_v) or "none",
            "fine_time_intervals": str(len(self._schedule.starts_ns)) if self._schedule else "0",
            "i2t_load": _fmt([x / t for x, t in zip(self._i2t, self._i2t_trip, strict=True)]),
            **self.fault_status(),
        }

    @property
    def i2t_load(self) -> np.ndarray:
        """X / I_rated^2 per motor (1.0 = trip level), shape (4,)."""
        return np.array([x / t for x, t in zip(self._i2t, self._i2t_trip, strict=True)])
