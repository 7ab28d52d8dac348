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
plus ``protection.soft_limit_margin``). ``step`` checks the MEASURED joint position of the previous
setpoint tick (its delayed sensors input) and the commanded theta_d(t_{k+80}). Tripped, the
controller holds its last setpoint (stop): every later ``step`` returns its counts with
qd_des = 0. Latched until :meth:`reset`. The law is :mod:`scara_main.kernel`, on a table of the
plan sampled ahead (the plan has no feedback).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scara_common.faults import Fault, KernelFaults, fault_values
from scara_common.graph import MAIN as SCHEDULE
from scara_common.kinematics import joint_to_counts
from scara_common.params import N_AXES, RobotParams
from scara_common.records import (
    TOPIC_DESIRED,
    TOPIC_PAYLOAD,
    TOPIC_SETPOINT,
    Encoder,
    Payload,
    Sensors,
    Setpoint,
)
from scara_common.timebase import MAIN_TICKS, tick_s

from scara_main import kernel
from scara_main.job import load_job, load_job_params
from scara_main.planner import Plan

__all__ = ["MainController", "from_job_file", "SCHEDULE"]



class MainController(KernelFaults):
    """Setpoints every 16 ms from a :class:`~scara_main.planner.Plan` (see module docstring)."""

    UNIT = "main"
    SCHEDULE = SCHEDULE

    def __init__(self, params: RobotParams, plan: Plan) -> None:
        if plan.params is not params and plan.params != params:
            raise ValueError("the plan was built for a different robot")
        self.params = params
        self.plan = plan
        self.period_ticks = MAIN_TICKS
        p = self.period_ticks
        total = plan.duration_ticks + plan.settle_ticks
        self._end_tick = -(-total // p) * p
        self.initial_counts: tuple[int, ...] = joint_to_counts(params, plan.q_start, rounding="nearest")
        self.table = kernel.setpoint_table(params, plan, self._end_tick // p + 1)
        self.kparams = kernel.make_params(params, self.initial_counts, np.asarray(plan.q_start, float))
        self._measured = np.zeros(N_AXES, np.int64)
        self._out_counts = np.zeros(N_AXES, np.int64)
        self._out_q = np.zeros(N_AXES)
        self._out_qd = np.zeros(N_AXES)
        self.reset()

    @property
    def end_tick(self) -> int:
        """Last tick of the run: the first multiple of 80 at or after duration + settle."""
        return self._end_tick

    def reset(self) -> None:
        """Forget the last tick stepped and any trip."""
        self.state = kernel.new_state()
        self._reset_faults()

    def _kernel_tripped(self) -> bool:
        return bool(self.state[0]["tripped"])

    def kernel_faults(self) -> list[Fault]:
        return kernel.trip_faults(self.params, self.state)

    def trip(self, fault: Fault) -> None:
        """Stop: hold the last setpoint from the next :meth:`step` on (e.g. a measured soft-limit fault).

        A fault of unit "main" is recorded in ``faults``; one of another unit only as ``disabled_by``.
        """
        if fault.unit == self.UNIT:
            if not self.tripped:
                self._external_trip(fault)
                self.state[0]["external"] = 1
            self.state[0]["tripped"] = 1
        elif self.disabled_by is None:
            self._external_disable(fault)
            self.state[0]["disabled"] = 1

    def step(self, tick: int, measured: Encoder | Sensors | None = None) -> Setpoint:
        """Setpoint S_n for the 16 ms period starting at ``tick`` (``tick % 80 == 0``, ``tick >= 0``).

        ``measured``: the encoder counts of tick - 80 (the block's delayed input), checked against the
        soft limits first (docs/faults.md).
        """
        if isinstance(tick, bool) or not isinstance(tick, (int, np.integer)):
            raise ValueError(f"tick must be an integer, got {tick!r}")
        tick = int(tick)
        if tick < 0 or tick % self.period_ticks:
            raise ValueError(f"the main controller runs at ticks k >= 0 with k % {self.period_ticks} == 0, got {tick}")
        row = tick // self.period_ticks
        if row >= self.table.rows:   # past the plan's end: the plan holds its final point
            self.table = kernel.setpoint_table(self.params, self.plan, max(2 * self.table.rows, row + 1))
        have = measured is not None
        if have:
            if measured.tick != tick - self.period_ticks:
                raise ValueError(f"tick {tick}: the measurement must be of tick {tick - self.period_ticks}, "
                                 f"got {measured.tick}")
            self._measured[:] = measured.counts
        t = self.table
        kg = kernel.step(self.kparams, self.state, t.counts, t.q_next, t.q_des, t.qd_des, t.payload_kg, tick, have,
                         tick - self.period_ticks, self._measured, self._out_counts, self._out_q, self._out_qd)
        return Setpoint(tick, tuple(self._out_counts.tolist()), float(kg), tuple(self._out_q.tolist()),  # type: ignore[arg-type]
                        tuple(self._out_qd.tolist()))  # type: ignore[arg-type]

    def io(self, tick: int, inputs: dict[str, object]) -> list[tuple[str, object]]:
        """The block on its schedule: the setpoint of ``tick`` (on the sensors of tick - 80, if any)
        for /scara/position_setpoint, /scara/payload and /scara/desired_joint_states."""
        sp = self.step(tick, inputs.get("encoder"))  # type: ignore[arg-type]
        return [(TOPIC_SETPOINT, sp), (TOPIC_PAYLOAD, Payload(tick, sp.payload_kg)), (TOPIC_DESIRED, sp)]

    def status(self) -> dict[str, str]:
        """Key/value strings for /diagnostics (deterministic: a function of the last tick stepped)."""
        return status(self.plan, self.end_tick, self.state, self.fault_status())

    def status_of(self, state: np.ndarray) -> dict[str, str]:
        """:meth:`status` of another state record of this controller (its own trips only)."""
        return status(self.plan, self.end_tick, state, fault_values(kernel.trip_faults(self.params, state), None))


def status(plan: Plan, end_tick: int, sa: np.ndarray, fault_status: dict[str, str]) -> dict[str, str]:
    """The main controller's /diagnostics values of a state record."""
    s = sa[0]
    tick = int(s["last_tick"])
    out = {"mode": "playback", "job": plan.job.name, "motions": str(len(plan.segments)), "end_tick": str(end_tick)}
    if tick < 0:
        out.update(tick="-", motion="-", motion_type="-", phase="idle")
        out.update(fault_status)
        return out
    t = tick_s(tick)
    i = plan.motion_index_at(t)
    out.update(
        tick=str(tick),
        motion=str(i) if i >= 0 else "-",
        motion_type=plan.segments[i].kind if i >= 0 else "-",
        phase=plan.phase_at(t) if tick < end_tick else "done",
        payload_kg=f"{plan.payload_at(t):g}",
    )
    if s["tripped"] or s["disabled"]:
        out["phase"] = "stopped"
    out.update(fault_status)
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
