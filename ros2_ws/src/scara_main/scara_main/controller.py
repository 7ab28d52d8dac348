"""MainController: the main controller's play back mode (Section III.1, Fig. 3). ROS-free.

=============== ========================= ============================================================
port            unit / type               meaning
=============== ========================= ============================================================
in  ``tick``    int (0.2 ms ticks)        k, a multiple of ``main_ticks`` (80: every 16 ms)
out ``counts``  tuple[int] (4,)           S_n = joint_to_counts(theta_d(t_{k+80})), nearest rounding:
                                          the desired encoder count at the END of the coming 16 ms
out ``payload`` kg                        plan.payload_at(t_k), held from t_k on
out ``q_des``   rad, rad, m, rad          theta_d(t_k) (analysis)
out ``qd_des``  rad/s, rad/s, m/s, rad/s  d theta_d / dt at t_k (analysis)
=============== ========================= ============================================================

theta_d is the plan of :mod:`scara_main.planner` (third-order velocity profile integrated,
Eq. 16; IK of Eqs. 2-5 on LIN/CIRC), converted to motor angle by the gear ratio and to
encoder pulses by the resolution (quadrature included). ``initial_counts`` is S_{-1}, the counts
of the start position, from which the axis controller interpolates to S_0.
Stateless apart from the last tick stepped (for :meth:`status`): ``step`` is a pure function of tick
until a trip.

Protection (docs/faults.md): soft joint limits (``scara_common.faults.soft_limits``, Table 1 range
plus ``protection.soft_limit_margin``). ``step`` checks the commanded theta_d(t_{k+80}); the composer
checks the MEASURED joint position with ``scara_common.faults.check_soft_limits`` and calls
:meth:`trip`. Tripped, the controller holds its last setpoint (stop): every later ``step`` returns
its counts with qd_des = 0. Latched until :meth:`reset`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scara_common.converters import round_half_away_array
from scara_common.faults import Fault, FaultLatch, check_soft_limits, soft_limits
from scara_common.kinematics import TWO_PI, counts_per_rev, gear_ratios, joint_to_counts
from scara_common.params import RobotParams
from scara_common.records import Setpoint
from scara_common.timebase import TICK_NS, tick_s

from scara_main.job import load_job, load_job_params
from scara_main.planner import Plan

__all__ = ["MainController", "SetpointTable", "from_job_file"]


@dataclass(frozen=True)
class SetpointTable:
    """What :meth:`MainController.step` returns for N ticks, as arrays (row n: tick ``ticks[n]``).

    ``counts`` int64 (N, 4) encoder counts; ``payload_kg`` (N,) kg; ``q_des`` (N, 4) rad, rad, m,
    rad; ``qd_des`` (N, 4) rad/s, rad/s, m/s, rad/s.
    """

    ticks: np.ndarray
    counts: np.ndarray
    payload_kg: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray


class MainController(FaultLatch):
    """Setpoints every 16 ms from a :class:`~scara_main.planner.Plan` (see module docstring)."""

    UNIT = "main"

    def __init__(self, params: RobotParams, plan: Plan) -> None:
        if plan.params is not params and plan.params != params:
            raise ValueError("the plan was built for a different robot")
        self.params = params
        self.plan = plan
        self.period_ticks = params.timing.main_ticks
        p = self.period_ticks
        total = plan.duration_ticks + plan.settle_ticks
        self._end_tick = -(-total // p) * p
        self.initial_counts: tuple[int, ...] = joint_to_counts(params, plan.q_start, rounding="nearest")
        self.reset()

    @property
    def end_tick(self) -> int:
        """Last tick of the run: the first multiple of 80 at or after duration + settle."""
        return self._end_tick

    def reset(self) -> None:
        """Forget the last tick stepped and any trip."""
        self._last_tick: int | None = None
        self._held: tuple[tuple[int, ...], tuple[float, ...]] = (
            self.initial_counts, tuple(float(v) for v in self.plan.q_start))   # last setpoint: counts, q
        self._reset_faults()

    def trip(self, fault: Fault) -> None:
        """Stop: hold the last setpoint from the next :meth:`step` on (e.g. a measured soft-limit fault).

        A fault of unit "main" is recorded in ``faults``; one of another unit only as ``disabled_by``.
        """
        if fault.unit == self.UNIT:
            if not self.tripped:
                self._trip([fault])
        elif self.disabled_by is None:
            self.disabled_by = fault

    def check_measured(self, tick: int, q) -> Fault | None:
        """Soft-limit check of the MEASURED joint position q (rad; Z m); trips on a violation."""
        fault = check_soft_limits(self.params, q, tick, what="measured")
        if fault is not None:
            self.trip(fault)
        return fault

    def step(self, tick: int) -> Setpoint:
        """Setpoint S_n for the 16 ms period starting at ``tick`` (``tick % 80 == 0``, ``tick >= 0``)."""
        if isinstance(tick, bool) or not isinstance(tick, (int, np.integer)):
            raise ValueError(f"tick must be an integer, got {tick!r}")
        tick = int(tick)
        if tick < 0 or tick % self.period_ticks:
            raise ValueError(f"the main controller runs at ticks k >= 0 with k % {self.period_ticks} == 0, got {tick}")
        self._last_tick = tick
        if not self.safe_state:
            q_next, _, _ = self.plan.sample(tick_s(tick + self.period_ticks))
            fault = check_soft_limits(self.params, q_next, tick, what="commanded")
            if fault is not None:
                self.trip(fault)
        if self.safe_state:   # hold the last setpoint: stop
            counts, q_held = self._held
            return Setpoint(tick=tick, counts=counts, payload_kg=self.plan.payload_at(tick_s(tick)),  # type: ignore[arg-type]
                            q_des=q_held, qd_des=(0.0,) * 4)  # type: ignore[arg-type]
        q_now, qd_now, _ = self.plan.sample(tick_s(tick))
        counts = joint_to_counts(self.params, q_next, rounding="nearest")
        self._held = (counts, tuple(float(v) for v in q_next))
        return Setpoint(
            tick=tick,
            counts=counts,  # type: ignore[arg-type]
            payload_kg=self.plan.payload_at(tick_s(tick)),
            q_des=tuple(float(v) for v in q_now),  # type: ignore[arg-type]
            qd_des=tuple(float(v) for v in qd_now),  # type: ignore[arg-type]
        )

    def setpoints(self, n_periods: int) -> SetpointTable | None:
        """The setpoints of ``step(0), step(80), ..., step(80 (n_periods - 1))`` in one pass.

        Bit-identical to the repeated :meth:`step` (one :meth:`Plan.sample` of all the instants:
        the plan is evaluated element by element; the counts as ``joint_to_counts``, the same
        float operations, exact rounding) and leaves the controller as those steps would. None
        (nothing changed) when the controller is not in its initial state, or when a commanded
        position is outside the soft limits or not finite: step tick by tick then, which trips.
        """
        p = self.period_ticks
        if n_periods < 1 or self._last_tick is not None or self.safe_state or self.params.protection is None:
            return None
        ticks = np.arange(n_periods + 1, dtype=np.int64) * p
        q, qd, _ = self.plan.sample(ticks * TICK_NS * 1e-9)   # tick_s of every tick, t_k and t_{k+80}
        q_next = q[1:]
        lo, hi = np.array(soft_limits(self.params)).T
        if not (np.isfinite(q_next).all() and ((lo <= q_next) & (q_next <= hi)).all()):
            return None
        c = gear_ratios(self.params) * q_next * counts_per_rev(self.params) / TWO_PI
        if not np.isfinite(c).all():
            return None
        counts = round_half_away_array(c).astype(np.int64)
        payload = np.array([self.plan.payload_at(tick_s(int(k))) for k in ticks[:-1]])
        self._last_tick = int(ticks[-2])
        self._held = (tuple(int(v) for v in counts[-1]), tuple(float(v) for v in q_next[-1]))
        return SetpointTable(ticks[:-1], counts, payload, q[:-1].copy(), qd[:-1].copy())

    def status_at(self, tick: int) -> dict[str, str]:
        """:meth:`status` as it was right after ``step(tick)`` of an untripped run (see :meth:`setpoints`)."""
        last = self._last_tick
        self._last_tick = int(tick)
        try:
            return self.status()
        finally:
            self._last_tick = last

    def status(self) -> dict[str, str]:
        """Key/value strings for /diagnostics (deterministic: a function of the last tick stepped)."""
        plan = self.plan
        tick = self._last_tick
        out = {
            "mode": "playback",
            "job": plan.job.name,
            "motions": str(len(plan.segments)),
            "end_tick": str(self.end_tick),
        }
        if tick is None:
            out.update(tick="-", motion="-", motion_type="-", phase="idle")
            out.update(self.fault_status())
            return out
        t = tick_s(tick)
        i = plan.motion_index_at(t)
        out.update(
            tick=str(tick),
            motion=str(i) if i >= 0 else "-",
            motion_type=plan.segments[i].kind if i >= 0 else "-",
            phase=plan.phase_at(t) if tick < self.end_tick else "done",
            payload_kg=f"{plan.payload_at(t):g}",
        )
        if self.safe_state:
            out["phase"] = "stopped"
        out.update(self.fault_status())
        return out


def from_job_file(path: str | Path, params: RobotParams | None = None) -> tuple[RobotParams, Plan, MainController]:
    """Load a job file (its own robot file unless ``params`` is given), plan it, build the controller.

    Raises :class:`~scara_main.job.JobError` (or its subclass PlanError) on any problem.
    """
    if params is None:
        params = load_job_params(path)
    job = load_job(path, params)
    plan = Plan(params, job)
    return params, plan, MainController(params, plan)
