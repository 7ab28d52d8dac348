"""The plant core: integrated 12-state model (Eq. 22), RK4 over fine time intervals, sensing.

=========== ======================================== ===========================================
port        type                                     meaning
=========== ======================================== ===========================================
sense(k)    -> Sensors(k, counts, current_adc)       Y(t_k): encoder counts floor(theta_m CPR / 2 pi)
                                                     and current A/D codes (Python ints)
advance(k)  PwmSchedule of [t_k, t_k+1)              Y(t_k) -> Y(t_k+1); then ``tick`` = k + 1
joint_state -> JointSample                           SI link side and motor side of Y(t_k)
=========== ======================================== ===========================================

Update: switched mode integrates one classical RK4 step per fine time interval j of the schedule
with V_a = states[j] * DCV (Section IV, Fig. 5); averaged mode one RK4 step over the period at
the mean applied voltage. ``implementation="fast"`` runs the compiled kernel (scara_plant.kernel),
``"reference"`` the numpy model (scara_plant.model), the oracle; both agree to rounding.

Current A/D at the tick instant:
``code = clamp(round_half_away(I / I_fs * 2^(bits-1)), -2^(bits-1), 2^(bits-1) - 1)``.

Hold rule: the state, and therefore ``sense``/``joint_state``, is Y(t_tick) until ``advance(tick)``.

Protection (docs/faults.md): :meth:`Plant.trip` (the plant node's PWM watchdog) switches the power
stage off: from then on ``advance`` ignores the schedule (it may be None) and integrates with every
bridge in freewheel (0 V: the armature is shorted through the low side, dynamic braking).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scara_common.faults import INACTIVE, Fault, KernelFaults, fault_values, pwm_off_schedule
from scara_common.graph import PLANT as SCHEDULE
from scara_common.params import N_AXES, RobotParams
from scara_common.records import (
    ROW_INDEX,
    TOPIC_CLOCK,
    TOPIC_ENCODER,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    Encoder,
    PwmSchedule,
    Sensors,
)
from scara_common.timebase import JOINT_STATE_TICKS, POSITION_TICKS, TICK_NS

from scara_plant import dynamics, kernel, model
from scara_plant.actuator import ActuatorArrays, link_torque
from scara_plant.robot import Robot

__all__ = ["JointSample", "Plant", "MODES", "IMPLEMENTATIONS", "SCHEDULE"]

MODES = ("switched", "averaged")
IMPLEMENTATIONS = ("fast", "reference")



@dataclass(frozen=True, eq=False)
class JointSample:
    """The state at ``tick`` in SI, arrays of shape (4,) in axis order A, B, Z, W.

    ``q`` rad (Z m), ``qd`` rad/s (Z m/s), ``tau_link`` N m (Z N): the torque the transmission
    delivers to the link, D qdd + H + G + b_joint qd (Eq. 11's tau_i) with qdd from Eq. (20);
    ``theta_m`` rad, ``omega_m`` rad/s, ``tau_m`` = K_t I_a N m (Eq. 10), ``i_A`` armature current A.
    """

    tick: int
    q: np.ndarray
    qd: np.ndarray
    tau_link: np.ndarray
    theta_m: np.ndarray
    omega_m: np.ndarray
    tau_m: np.ndarray
    i_A: np.ndarray


class Plant(KernelFaults):
    """SCARA robot with its four DC servo motors, H-bridges and sensors (the emulated hardware).

    ``q0`` (4,) initial joint vector (rad; Z m), default joint zero; currents and speeds start at 0.
    ``payload_kg``: point mass at the flange (0..max_payload_kg). ``mode``: "switched" | "averaged".
    ``implementation``: "fast" (compiled kernel) | "reference" (numpy). ``locked_axes``: indices of
    blocked joints (brake/obstacle): their theta_m and w stay constant (w = 0), their current still
    obeys Eq. (8) with zero back emf. Raises ``ValueError`` for any invalid option.
    """

    UNIT = "plant"
    SCHEDULE = SCHEDULE

    def __init__(
        self,
        params: RobotParams,
        *,
        q0: Sequence[float] | np.ndarray | None = None,
        payload_kg: float = 0.0,
        mode: str = "switched",
        implementation: str = "fast",
        locked_axes: Iterable[int] = (),
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}, got {implementation!r}")
        q = np.zeros(N_AXES) if q0 is None else np.array(q0, dtype=float)
        if q.shape != (N_AXES,) or not np.isfinite(q).all():
            raise ValueError(f"q0 must be 4 finite numbers (rad; Z m), got {q0!r}")
        self.params = params
        self.mode = mode
        self.implementation = implementation
        self._arr = ActuatorArrays.from_params(params, tuple(locked_axes))
        self.kparams = kernel.make_params(params, self._arr, averaged=mode == "averaged")
        self._payload0 = float(payload_kg)
        self._k0 = dynamics.constants(params, self._payload0)  # validates the payload
        self._kcache: dict[float, np.ndarray] = {self._payload0: self._k0}
        self._y0 = np.concatenate([np.zeros(N_AXES), self._arr.n * q, np.zeros(N_AXES)])
        self._counts = np.zeros(N_AXES, np.int64)
        self._codes = np.zeros(N_AXES, np.int64)
        self._starts = np.zeros(32, np.int64)
        self._rowcodes = np.zeros(32, np.int64)
        self._js = np.zeros((len(kernel.JS_FIELDS), N_AXES))
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to the initial state: tick 0, Y = [0, n q0, 0], the initial payload."""
        self.kstate = kernel.new_state(self.kparams, self._y0, self._k0, self._payload0)
        self._tick = 0    # mirror of the state's tick (read every step)
        self._reset_faults()

    @property
    def tick(self) -> int:
        """The state is Y(t_tick)."""
        return self._tick

    @tick.setter
    def tick(self, tick: int) -> None:
        """Declare the current state to be Y(t_tick) (tests, fault injection: with :meth:`set_state`)."""
        self.kstate[0]["tick"] = int(tick)
        self._tick = int(tick)

    def _kernel_tripped(self) -> bool:
        return False   # the plant trips only from outside

    def trip(self, fault: Fault) -> None:
        """Power stage off (PWM watchdog): every later ``advance`` freewheels all bridges.

        A fault of unit "plant" is recorded in ``faults``; one of another unit only as ``disabled_by``.
        """
        if fault.unit == self.UNIT:
            self._external_trip(fault)
        elif self.disabled_by is None:
            self._external_disable(fault)
        self.kstate[0]["off"] = 1

    def inhibit(self) -> None:
        """Power stage off without a fault (the node deactivated), the state kept, until :meth:`release`."""
        if not self.safe_state:
            self._external_disable(Fault(int(self.kstate[0]["tick"]), self.UNIT, None, INACTIVE))
            self.kstate[0]["off"] = 1

    def release(self) -> None:
        """End of :meth:`inhibit` (the node activated again): the bridges follow the PWM again."""
        d = self._disabler
        if d is not None and d.kind == INACTIVE:
            self._disabler = None
            if not self.tripped:
                self.kstate[0]["off"] = 0

    def clear_trip(self) -> list[Fault]:
        """Clear the trip (fault reset, its cause gone): the bridges follow the PWM again from the next
        tick (unless inhibited or disabled from outside). Returns the faults cleared."""
        cleared = list(self.faults)
        self._external = None
        self._latched = None
        if self._disabler is None:
            self.kstate[0]["off"] = 0
        return cleared

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics (state at ``tick``, faults)."""
        return {**self._status(self.joint_state(), self.payload_kg), **self.fault_status()}

    def status_of(self, state: np.ndarray) -> dict[str, str]:
        """:meth:`status` of another state record of this plant (a snapshot of its own state: the
        plant trips only from outside, reported once the snapshot has its power stage off)."""
        js = self._js
        kernel.joint_sample(self.kparams, state, js)
        s = state[0]
        sample = JointSample(int(s["tick"]), js[0].copy(), js[1].copy(), js[6].copy(), js[3].copy(), js[4].copy(),
                             js[5].copy(), s["y"][0:4].copy())
        off = bool(s["off"])
        faults = [self._external] if off and self._external is not None else []
        return {**self._status(sample, float(s["payload_kg"])),
                **fault_values(faults, self._disabler if off else None)}

    def _status(self, js: JointSample, payload_kg: float) -> dict[str, str]:
        return {
            "tick": str(js.tick),
            "mode": self.mode,
            "payload_kg": f"{payload_kg:g}",
            "q": ", ".join(f"{v:.6g}" for v in js.q),
            "current_A": ", ".join(f"{v:.6g}" for v in js.i_A),
        }

    def robot_description(self) -> str:
        """The URDF of the robot with the initial payload (/robot_description)."""
        try:
            return _urdf(self.params, self._payload0)
        except TypeError:   # params that do not hash: built each time
            return Robot(self.params).urdf(self._payload0)

    @property
    def locked_axes(self) -> tuple[int, ...]:
        """Indices of the blocked joints."""
        return self._arr.locked_axes

    @property
    def payload_kg(self) -> float:
        """Payload (kg) used by the next ``advance``."""
        return float(self.kstate[0]["payload_kg"])

    @property
    def actuator(self) -> ActuatorArrays:
        """The actuator constants the model uses."""
        return self._arr

    @property
    def dynamic_constants(self) -> np.ndarray:
        """The payload's dynamic constants k (scara_plant.dynamics.constants) in force."""
        return self.kstate[0]["k"].copy()

    @property
    def state(self) -> np.ndarray:
        """Copy of Y (12,) = [I_a (A), theta_m (rad), thetadot_m (rad/s)] at ``tick``."""
        return self.kstate[0]["y"].copy()

    def set_state(self, y: Sequence[float] | np.ndarray) -> None:
        """Overwrite Y (12,) at the current tick (tests, fault injection). Locked axes keep w = 0."""
        arr = np.array(y, dtype=float)
        if arr.shape != (model.N_STATE,) or not np.isfinite(arr).all():
            raise ValueError(f"state must be 12 finite numbers [I_a, theta_m, thetadot_m], got {y!r}")
        arr[8:12] *= self._arr.free
        self.kstate[0]["y"] = arr

    def constants_for(self, kg: float) -> np.ndarray:
        """dynamics.constants of a payload (validated; cached: a pure function of the payload)."""
        k = self._kcache.get(kg)
        if k is None:
            k = self._kcache[kg] = dynamics.constants(self.params, kg)
        return k

    def set_payload(self, kg: float) -> None:
        """Point mass at the flange (kg, 0..max_payload_kg) from the next ``advance`` on."""
        kg = float(kg)
        kernel.set_constants(self.kparams, self.kstate, self.constants_for(kg), kg)

    # ------------------------------------------------------------------ sensing

    def sense(self, tick: int) -> Sensors:
        """Encoder counts and current A/D codes of Y(t_tick); ``tick`` must be the current tick."""
        if tick != self._tick:
            self._check_tick(tick, "sense")
        kernel.sense(self.kparams, self.kstate, self._counts, self._codes)
        return Sensors(tick, tuple(self._counts.tolist()), tuple(self._codes.tolist()))  # type: ignore[arg-type]

    def joint_state(self) -> JointSample:
        """The state at ``tick`` in SI (see :class:`JointSample`)."""
        y = self.state
        if self.implementation == "reference":
            arr, k = self._arr, self.kstate[0]["k"]
            omega = y[8:12] * arr.free
            q, qd = y[4:8] / arr.n, omega / arr.n
            qdd = model.derivative(y, np.zeros(N_AXES), arr, k)[8:12] / arr.n
            return JointSample(self.tick, q, qd, link_torque(arr, q, qd, qdd, k), y[4:8], omega, arr.kt * y[0:4],
                               y[0:4])
        js = self._js
        kernel.joint_sample(self.kparams, self.kstate, js)
        q, qd, _, theta_m, omega_m, tau_m, tau_link = (js[j].copy() for j in range(len(kernel.JS_FIELDS)))
        return JointSample(self.tick, q, qd, tau_link, theta_m, omega_m, tau_m, y[0:4])

    # ------------------------------------------------------------------ the block on the schedule

    def publish(self, tick: int) -> list[tuple[str, object]]:
        """The outputs of Y(t_tick) due at ``tick`` (SCHEDULE order): the URDF at 0, Sensors, every 8 ticks
        the Encoder counts, every 5 ticks the joint sample for /scara/joint_states and
        /scara/motor_states and the tick for /clock."""
        out: list[tuple[str, object]] = []
        if tick == 0:
            out.append((TOPIC_ROBOT_DESCRIPTION, self.robot_description()))
        sensors = self.sense(tick)
        out.append((TOPIC_SENSORS, sensors))
        if tick % POSITION_TICKS == 0:
            out.append((TOPIC_ENCODER, Encoder(tick, sensors.counts)))
        if tick % JOINT_STATE_TICKS == 0:
            js = self.joint_state()
            out += [(TOPIC_JOINT_STATES, js), (TOPIC_MOTOR_STATES, js), (TOPIC_CLOCK, tick)]
        return out

    def take(self, tick: int, inputs: dict[str, object]) -> None:
        """The inputs of ``tick``: the payload of the period (at k % 80 == 0) and the PWM schedule in
        force. Behind a link delay d (scara_common.schedule.Input.delay) that is the schedule the servo
        computed at tick - d, applied over [t_tick, t_tick+1); before the first one arrives (tick < d)
        every bridge is off (freewheel)."""
        pay = inputs.get("payload")
        if pay is not None:
            self.set_payload(pay.kg)   # type: ignore[attr-defined]
        pwm = inputs.get("pwm")
        if pwm is None:
            pwm = pwm_off_schedule(tick)
        elif pwm.tick != tick:          # type: ignore[attr-defined]
            pwm = dataclasses.replace(pwm, tick=tick)
        self._pwm_in = pwm

    def update(self, tick: int) -> None:
        """Integrate [t_tick, t_tick+1) with the PWM schedule taken for ``tick``."""
        self.advance(tick, self._pwm_in)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ integration

    def advance(self, tick: int, schedule: PwmSchedule | None) -> None:
        """Integrate Y over [t_tick, t_tick+1) with the schedule's bridge states; then tick += 1.

        Once tripped (or disabled) the schedule is ignored (None allowed): all bridges freewheel.
        """
        if tick != self._tick:
            self._check_tick(tick, "advance")
        if self.safe_state:
            schedule = pwm_off_schedule(tick)
        elif schedule is None:
            raise ValueError(f"advance({tick}): a PWM schedule is required unless the plant is tripped")
        if schedule.tick != tick:
            raise ValueError(f"schedule is for tick {schedule.tick}, plant is at tick {tick}")
        n = self._coded_into(schedule)
        if self.implementation == "reference":
            s = self.kstate[0]
            integrate = model.integrate_schedule if self.mode == "switched" else model.integrate_averaged
            y = integrate(s["y"], schedule, float(self.kparams[0]["dcv"]), TICK_NS, self._arr, s["k"])
            if not math.isfinite(float(y.sum())):
                raise FloatingPointError(f"plant state became non-finite at tick {tick}: {y}")
            s["y"] = y
            s["tick"] = tick + 1
            self._tick = tick + 1
            return
        ok = kernel.advance(self.kparams, self.kstate, n, self._starts, self._rowcodes)
        self._tick = tick + 1
        if ok != kernel.OK:
            raise FloatingPointError(f"plant state became non-finite at tick {tick}: {self.state}")

    def _check_tick(self, tick: int, what: str) -> None:
        if tick != self.tick:
            raise ValueError(f"{what}({tick}): the plant is at tick {self.tick}")

    def _coded_into(self, schedule: PwmSchedule) -> int:
        """The schedule's starts and row codes into the plant's arrays; returns the number of intervals."""
        n = len(schedule.starts_ns)
        if n > self._starts.size:   # any valid schedule, not only the PWM generator's <= 17 intervals
            self._starts, self._rowcodes = np.zeros(2 * n, np.int64), np.zeros(2 * n, np.int64)
        if schedule.codes is not None and len(schedule.codes) == n:
            self._starts[:n] = schedule.starts_ns
            self._rowcodes[:n] = schedule.codes
            return n
        starts, codes = self._coded(schedule)
        self._starts[:n] = starts
        self._rowcodes[:n] = codes
        return n

    @staticmethod
    def _coded(schedule: PwmSchedule) -> tuple[np.ndarray, np.ndarray]:
        """(starts_ns, row codes) int64 of a schedule, validated unless its producer coded it."""
        starts, states = schedule.starts_ns, schedule.states
        if schedule.codes is not None and len(schedule.codes) == len(starts):
            return np.array(starts, np.int64), np.array(schedule.codes, np.int64)
        where = f"schedule of tick {schedule.tick}"
        if len(starts) == 0 or len(states) != len(starts):
            raise ValueError(f"{where}: needs one state row per FTI, got {len(starts)} starts, {len(states)} rows")
        ok = all(isinstance(t, (int, np.integer)) and not isinstance(t, bool) for t in starts)
        s = np.array(starts, dtype=np.int64) if ok else np.zeros(0, np.int64)
        if not ok or s[0] != 0 or s[-1] >= TICK_NS or (s.size > 1 and np.diff(s).min() <= 0):
            raise ValueError(
                f"{where}: starts_ns must be strictly increasing integers from 0, below {TICK_NS} ns, "
                f"got {starts!r}"
            )
        try:
            codes = [ROW_INDEX[tuple(r)] if all(type(b) is not bool and isinstance(b, (int, np.integer))
                                                for b in r) else -1 for r in states]
        except (KeyError, TypeError):
            codes = [-1]
        if -1 in codes:
            raise ValueError(f"{where}: bridge states must be rows of 4 integers in -1, 0, +1, got {states!r}")
        return s, np.array(codes, np.int64)


@functools.lru_cache(maxsize=16)
def _urdf(params: RobotParams, payload_kg: float) -> str:
    """``Robot(params).urdf(payload_kg)``, kept per robot and payload (every run of a sweep sends it)."""
    return Robot(params).urdf(payload_kg)
