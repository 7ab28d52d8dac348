"""ROS 2 node of the plant: publishes the samples of tick k, waits for /scara/pwm k, integrates [t_k, t_k+1).

Start position and end: from the job file (``job``: the plan's start point and the main
controller's end tick) or given as ``q0`` (rad, rad, m, rad) and ``stop_tick``; an explicit
``stop_tick`` >= 0 overrides the job's. Publishes ``/robot_description`` (latched), and per
tick ``/scara/sensors``; every 5 ticks ``/clock``, ``/scara/joint_states``,
``/scara/motor_states``; every 500 ticks (and on the tick a fault appeared) ``/diagnostics``.
The samples of ``stop_tick`` are published; nothing is integrated after it.

PWM watchdog (docs/faults.md). Wall-clock watchdog (``watchdog_timeout_s``, :class:`scara_ros.watchdog.WallWatchdog`):
armed by the first ``/scara/pwm``; when the PWM of the tick the plant waits for is
``watchdog_timeout_s`` late, the core trips (``Plant.trip``: bridges freewheel), the node logs an
error and publishes ``/diagnostics`` (ERROR) stamped with that tick, and keeps waiting: a PWM that
still arrives is integrated with the bridges off (``advance(k, None)``), so the run can still end.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.parameter import Parameter
from scara_common.faults import INACTIVE, Fault
from scara_main.controller import from_job_file
from scara_main.job import JobError
from scara_ros.host import BlockNode, Host, run_nodes
from scara_ros.managed import add_reset_service
from scara_ros.params import NodeParameterError, Param, existing_file, one_of
from scara_ros.watchdog import PLANT_TIMEOUT_S, WallWatchdog, check_timeout

from scara_plant.plant import MODES, Plant


def _q0_check(v: Any) -> str | None:
    return None if len(v) == 4 else f"must be 4 numbers (rad, rad, m, rad), got {list(v)}"


class PlantNode(BlockNode):
    def __init__(self) -> None:
        super().__init__("scara_plant", [
            Param("job", "", "job file: start position and stop tick of its plan", existing_file),
            Param("q0", Parameter.Type.DOUBLE_ARRAY, "start joint vector (rad, rad, m, rad) without a job", _q0_check),
            Param("stop_tick", -1, "last tick (-1: the job's end tick)", lambda v: None if v >= -1 else "must be >= 0"),
            Param("pwm_mode", "switched", "plant integration of the PWM schedule", one_of(*MODES)),
            Param("payload_kg", Parameter.Type.DOUBLE, "payload (kg) until the first /scara/payload, without a "
                  "job (default 0; a job gives its own)", lambda v: None if v >= 0 else "must be >= 0 kg"),
            Param("watchdog_timeout_s", PLANT_TIMEOUT_S, "wall s without the PWM of the awaited tick "
                  "before the bridges go off (0: never)", check_timeout),
        ])
        add_reset_service(self)

    def configure(self) -> None:
        q0, stop, kg = self.p["q0"], self.p["stop_tick"], self.p["payload_kg"]
        if self.p["job"]:
            try:
                _, plan, main = from_job_file(self.p["job"], self.robot)
            except JobError as exc:
                raise NodeParameterError(self.get_name(), "job", str(exc)) from None
            if kg is not None:
                raise NodeParameterError(self.get_name(), "payload_kg", "the job gives the payload (its motions' "
                                         "payload:); pass payload_kg only without a job")
            q0 = q0 if q0 is not None else list(plan.q_start)
            stop = stop if stop >= 0 else main.end_tick
            kg = plan.payload_at(0.0)
        kg = 0.0 if kg is None else kg
        if q0 is None or stop < 0:
            raise NodeParameterError(self.get_name(), "job", "give a job, or both q0 and stop_tick")
        self.last_tick = stop
        try:
            self.core = Plant(self.robot, q0=q0, payload_kg=kg, mode=self.p["pwm_mode"])
        except ValueError as exc:
            raise NodeParameterError(self.get_name(), "payload_kg/q0", str(exc)) from None
        self.watchdogs = {"pwm": WallWatchdog(self.p["watchdog_timeout_s"], "plant", what="pwm")}

    def on_watchdog(self, host: Host, name: str, fault: Fault) -> None:
        """Trip once the awaited PWM is late (the lockstep stays intact: a late PWM is applied with the
        bridges off)."""
        self.core.trip(fault)
        self.get_logger().error(f"{fault.message}: bridges off (freewheel); a late PWM is applied with the bridges off")
        host.emit_diagnostics_now(self)

    def arm(self, host: Host, on: bool) -> None:
        """Activate: the bridges follow the PWM again; deactivate: power stage off (no fault), the state kept."""
        if on:
            self.core.release()
        else:
            self.core.inhibit()

    def reset_fault(self, host: Host) -> tuple[bool, str]:
        """Clear a watchdog or deadline trip once the PWM is back (docs/faults.md): the PWM of the tick
        it tripped at has arrived (the plant runs past it), or, in real time, the last PWM was in time."""
        core = self.core
        if not core.tripped:
            d = core.disabled_by
            if d is not None and d.kind != INACTIVE:
                return False, f"not tripped: disabled by {d.message}"
            return False, "no protection tripped"
        f = core.faults[-1]
        why = None
        if f.kind == "watchdog" and host.runner.tick <= f.tick:
            why = f"the PWM of tick {f.tick} has not arrived"
        elif f.kind == "deadline":
            why = host.deadline_cause("plant.pwm")
        if why:
            return False, f"{f.message}: its cause is not gone: {why}"
        cleared = core.clear_trip()
        wd = self.watchdogs.get("pwm")
        if wd is not None:
            wd.expired = False
        host.rearm_deadline("plant.pwm")
        return True, "cleared " + "; ".join(x.message for x in cleared)


def main(args: list[str] | None = None) -> int:
    return run_nodes([PlantNode], args)


if __name__ == "__main__":
    sys.exit(main())
