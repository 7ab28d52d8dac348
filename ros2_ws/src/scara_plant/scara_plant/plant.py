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
the mean applied voltage. ``implementation="fast"`` runs the numba kernel (scara_plant.fast),
``"reference"`` the numpy model (scara_plant.model); both agree to rounding.

Current A/D at the tick instant:
``code = clamp(round_half_away(I / I_fs * 2^(bits-1)), -2^(bits-1), 2^(bits-1) - 1)``.

Hold rule: the state, and therefore ``sense``/``joint_state``, is Y(t_tick) until ``advance(tick)``.

Protection (docs/faults.md): :meth:`Plant.trip` (the plant node's PWM watchdog) switches the power
stage off: from then on ``advance`` ignores the schedule (it may be None) and integrates with every
bridge in freewheel (0 V: the armature is shorted through the low side, dynamic braking).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scara_common.faults import Fault, FaultLatch, pwm_off_schedule
from scara_common.kinematics import TWO_PI, round_half_away
from scara_common.params import N_AXES, RobotParams
from scara_common.records import PwmSchedule, Sensors

from scara_plant import dynamics, fast, model
from scara_plant.actuator import ActuatorArrays, link_torque

__all__ = ["JointSample", "Plant", "MODES", "IMPLEMENTATIONS"]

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


class Plant(FaultLatch):
    """SCARA robot with its four DC servo motors, H-bridges and sensors (the emulated hardware).

    ``q0`` (4,) initial joint vector (rad; Z m), default joint zero; currents and speeds start at 0.
    ``payload_kg``: point mass at the flange (0..max_payload_kg). ``mode``: "switched" | "averaged".
    ``implementation``: "fast" (numba) | "reference" (numpy). ``locked_axes``: indices of blocked
    joints (brake/obstacle): their theta_m and w stay constant (w = 0), their current still obeys
    Eq. (8) with zero back emf. Raises ``ValueError`` for any invalid option.
    """

    UNIT = "plant"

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
        self._payload0 = float(payload_kg)
        self._k0 = dynamics.constants(params, self._payload0)  # validates the payload
        self._dcv = float(params.drive.bus_voltage_V)
        self._tick_ns = int(params.timing.tick_ns)
        self._adc_half = 1 << (params.drive.current_adc_bits - 1)
        self._adc_fs = tuple(params.drive.current_adc_full_scale_A)
        self._cpr = tuple(float(m.counts_per_rev) for m in params.motors)
        self._y0 = np.concatenate([np.zeros(N_AXES), self._arr.n * q, np.zeros(N_AXES)])
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to the initial state: tick 0, Y = [0, n q0, 0], the initial payload."""
        self.tick = 0
        self._y = self._y0.copy()
        self._payload = self._payload0
        self._k = self._k0.copy()
        self._reset_faults()

    def trip(self, fault: Fault) -> None:
        """Power stage off (PWM watchdog): every later ``advance`` freewheels all bridges.

        A fault of unit "plant" is recorded in ``faults``; one of another unit only as ``disabled_by``.
        """
        if fault.unit == self.UNIT:
            if not self.tripped:
                self._trip([fault])
        elif self.disabled_by is None:
            self.disabled_by = fault

    def status(self) -> dict[str, str]:
        """Deterministic key/value strings for /diagnostics (state at ``tick``, faults)."""
        js = self.joint_state()
        return {
            "tick": str(self.tick),
            "mode": self.mode,
            "payload_kg": f"{self.payload_kg:g}",
            "q": ", ".join(f"{v:.6g}" for v in js.q),
            "current_A": ", ".join(f"{v:.6g}" for v in js.i_A),
            **self.fault_status(),
        }

    @property
    def locked_axes(self) -> tuple[int, ...]:
        """Indices of the blocked joints."""
        return self._arr.locked_axes

    @property
    def payload_kg(self) -> float:
        """Payload (kg) used by the next ``advance``."""
        return self._payload

    @property
    def actuator(self) -> ActuatorArrays:
        """The actuator constants the model uses."""
        return self._arr

    @property
    def state(self) -> np.ndarray:
        """Copy of Y (12,) = [I_a (A), theta_m (rad), thetadot_m (rad/s)] at ``tick``."""
        return self._y.copy()

    def set_state(self, y: Sequence[float] | np.ndarray) -> None:
        """Overwrite Y (12,) at the current tick (tests, fault injection). Locked axes keep w = 0."""
        arr = np.array(y, dtype=float)
        if arr.shape != (model.N_STATE,) or not np.isfinite(arr).all():
            raise ValueError(f"state must be 12 finite numbers [I_a, theta_m, thetadot_m], got {y!r}")
        arr[8:12] *= self._arr.free
        self._y = arr

    def set_payload(self, kg: float) -> None:
        """Point mass at the flange (kg, 0..max_payload_kg) from the next ``advance`` on."""
        self._k = dynamics.constants(self.params, float(kg))
        self._payload = float(kg)

    # ------------------------------------------------------------------ sensing

    def sense(self, tick: int) -> Sensors:
        """Encoder counts and current A/D codes of Y(t_tick); ``tick`` must be the current tick."""
        self._check_tick(tick, "sense")
        y = self._y.tolist()
        # floor(theta_m * CPR / 2 pi), the same expression as kinematics.motor_to_counts
        counts = tuple(math.floor(y[4 + i] * self._cpr[i] / TWO_PI) for i in range(N_AXES))
        half = self._adc_half
        codes = tuple(max(-half, min(half - 1, round_half_away(y[i] / self._adc_fs[i] * half))) for i in range(N_AXES))
        return Sensors(tick, counts, codes)

    def joint_state(self) -> JointSample:
        """The state at ``tick`` in SI (see :class:`JointSample`)."""
        arr, y = self._arr, self._y
        i_a = y[0:4].copy()
        theta_m = y[4:8].copy()
        omega_m = y[8:12] * arr.free
        q = theta_m / arr.n
        qd = omega_m / arr.n
        # qdd from Eq. (20): independent of V_a, so any voltage gives the same acceleration
        if self.implementation == "fast":
            dy = np.empty(model.N_STATE)
            fast.derivative_kernel(y, np.zeros(N_AXES), arr.packed, self._k, dy)
        else:
            dy = model.derivative(y, np.zeros(N_AXES), arr, self._k)
        qdd = dy[8:12] / arr.n
        return JointSample(
            tick=self.tick,
            q=q,
            qd=qd,
            tau_link=link_torque(arr, q, qd, qdd, self._k),
            theta_m=theta_m,
            omega_m=omega_m,
            tau_m=arr.kt * i_a,
            i_A=i_a,
        )

    # ------------------------------------------------------------------ integration

    def advance(self, tick: int, schedule: PwmSchedule | None) -> None:
        """Integrate Y over [t_tick, t_tick+1) with the schedule's bridge states; then tick += 1.

        Once tripped (or disabled) the schedule is ignored (None allowed): all bridges freewheel.
        """
        self._check_tick(tick, "advance")
        if self.safe_state:
            schedule = pwm_off_schedule(tick)
        elif schedule is None:
            raise ValueError(f"advance({tick}): a PWM schedule is required unless the plant is tripped")
        if schedule.tick != tick:
            raise ValueError(f"schedule is for tick {schedule.tick}, plant is at tick {tick}")
        coded = self._coded(schedule) if self.implementation == "fast" else None
        if coded is not None:   # the generator's own canonical schedule: validated by construction
            kernel = fast.integrate_period_coded if self.mode == "switched" else fast.averaged_period_coded
            y = kernel(self._y, coded, self._tick_ns, self._dcv, self._arr.packed, self._k, fast.ROW_TABLE)
        else:
            starts, states = self._schedule_arrays(schedule)
            if self.implementation == "fast":
                kernel = fast.integrate_period if self.mode == "switched" else fast.averaged_period
                y = kernel(self._y, starts, states, self._tick_ns, self._dcv, self._arr.packed, self._k)
            elif self.mode == "switched":
                y = model.integrate_schedule(self._y, schedule, self._dcv, self._tick_ns, self._arr, self._k)
            else:
                y = model.integrate_averaged(self._y, schedule, self._dcv, self._tick_ns, self._arr, self._k)
        if not math.isfinite(float(y.sum())):  # a NaN or inf anywhere propagates into the sum
            raise FloatingPointError(f"plant state became non-finite at tick {tick}: {y}")
        self._y = y
        self.tick = tick + 1

    def _check_tick(self, tick: int, what: str) -> None:
        if tick != self.tick:
            raise ValueError(f"{what}({tick}): the plant is at tick {self.tick}")

    def _coded(self, schedule: PwmSchedule) -> np.ndarray | None:
        """Fast path of :meth:`_schedule_arrays`: the schedule coded for the kernels
        (``fast.integrate_period_coded``) when its starts are Python ints, strictly increasing from 0
        below the period, and every row is a canonical object of ``scara_common.msgfields.BRIDGE_ROWS``
        (as scara_servo.pwm produces); None otherwise (then the full check runs)."""
        starts, states = schedule.starts_ns, schedule.states
        n = len(starts)
        if n == 0 or len(states) != n or starts[0] != 0:
            return None
        prev = -1
        for t in starts:
            if t.__class__ is not int or t <= prev:
                return None
            prev = t
        if prev >= self._tick_ns:
            return None
        code = fast.ROW_CODE   # keyed by id() of the immortal canonical rows: no other live object has one
        codes = [code.get(id(r), -1) for r in states]
        if -1 in codes:
            return None
        return np.array([*starts, *codes], dtype=np.int64)

    def _schedule_arrays(self, schedule: PwmSchedule) -> tuple[np.ndarray, np.ndarray]:
        """Validated (starts_ns int64 (nfti,), states int64 (nfti, 4)) of a schedule."""
        starts, states = schedule.starts_ns, schedule.states
        where = f"schedule of tick {schedule.tick}"
        if len(starts) == 0 or len(states) != len(starts):
            raise ValueError(f"{where}: needs one state row per FTI, got {len(starts)} starts, {len(states)} rows")
        s = np.array(starts)
        if s.dtype.kind not in "iu" or s[0] != 0 or s[-1] >= self._tick_ns or (s.size > 1 and np.diff(s).min() <= 0):
            raise ValueError(
                f"{where}: starts_ns must be strictly increasing integers from 0, below {self._tick_ns} ns, "
                f"got {starts!r}"
            )
        try:
            st = np.array(states)
        except ValueError:
            st = np.empty(0)
        if st.shape != (s.size, N_AXES) or st.dtype.kind not in "iu" or np.abs(st).max() > 1:
            raise ValueError(f"{where}: bridge states must be rows of 4 integers in -1, 0, +1, got {states!r}")
        return s.astype(np.int64, copy=False), st.astype(np.int64, copy=False)
