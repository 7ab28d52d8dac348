"""ROS 2 node of the plant: senses tick k, waits for /scara/pwm k, integrates [t_k, t_k+1).

Start position and end: from the job file (``job``: the plan's start point and the main
controller's end tick) or given as ``q0`` (rad, rad, m, rad) and ``stop_tick``; an explicit
``stop_tick`` >= 0 overrides the job's. Publishes ``/robot_description`` (latched), and per
tick ``/scara/sensors``; every 5 ticks ``/clock``, ``/scara/joint_states``,
``/scara/motor_states``; every 500 ticks (and on the tick a fault appeared) ``/diagnostics``.
The samples of ``stop_tick`` are published; nothing is integrated after it.

PWM watchdogs (docs/faults.md). Tick watchdog (``protection.watchdog_ms.plant_pwm``): kicked by
every ``/scara/pwm``, checked at every step; the node is strict lockstep (it never advances
without the schedule of the tick), so it cannot expire here (it is there for a free-running
driver). Wall-clock watchdog (``watchdog_timeout_s``, :class:`scara_ros.watchdog.WallWatchdog`):
armed by the first ``/scara/pwm``; when the PWM of the tick the plant waits for is
``watchdog_timeout_s`` late, the core trips (``Plant.trip``: bridges freewheel), the node logs an
error and publishes ``/diagnostics`` (ERROR) stamped with that tick, and keeps waiting: a PWM that
still arrives is integrated with the bridges off (``advance(k, None)``), so the run can still end.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from rclpy.parameter import Parameter
from scara_common import msgfields as wire
from scara_common.faults import Watchdog
from scara_common.records import (
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
)
from scara_common.timebase import DIAGNOSTICS_TICKS, JOINT_STATE_TICKS
from scara_ros import rclpy_msgs as convert
from scara_ros.lockstep import Input, Lockstep
from scara_ros.node_base import ScaraNode, run_node
from scara_ros.params import NodeParameterError, Param, existing_file, one_of
from scara_ros.watchdog import PLANT_TIMEOUT_S, WallWatchdog, check_timeout

from scara_plant.plant import MODES, Plant
from scara_plant.robot import Robot


def plant_status(plant: Plant) -> dict[str, str]:
    """The plant's /diagnostics values: the in-process engine's definition (one source)."""
    from scara_engine.inprocess import plant_status as status

    return status(plant)


def _q0_check(v: Any) -> str | None:
    return None if len(v) == 4 else f"must be 4 numbers (rad, rad, m, rad), got {list(v)}"


class PlantNode(ScaraNode):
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
        q0, stop, kg = self.p["q0"], self.p["stop_tick"], self.p["payload_kg"]
        if self.p["job"]:
            from scara_main.controller import from_job_file
            from scara_main.job import JobError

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
        self.stop_tick = stop
        try:
            self.core = Plant(self.robot, q0=q0, payload_kg=kg, mode=self.p["pwm_mode"])
        except ValueError as exc:
            raise NodeParameterError(self.get_name(), "payload_kg/q0", str(exc)) from None
        self.watchdog = Watchdog(self.robot.protection.plant_watchdog_ticks, "plant", what="pwm")
        self.wall_watchdog = WallWatchdog(self.p["watchdog_timeout_s"], "plant", what="pwm")
        p = self.robot.timing.main_ticks
        self.lock = Lockstep([Input("pwm"), Input("payload", hold=p, when=p)], last=stop - 1)
        for topic in (TOPIC_SENSORS, TOPIC_CLOCK, TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_DIAGNOSTICS,
                      TOPIC_ROBOT_DESCRIPTION):
            self.publisher(topic)
        self.subscribe(TOPIC_PWM, lambda b: self._offer("pwm", convert.pwm_from_cdr(b)), raw=True)
        self.subscribe(TOPIC_PAYLOAD, lambda m: self._offer("payload", wire.decode_payload(m)))
        self._urdf = Robot(self.robot).urdf(kg)

    def start(self) -> None:
        """/robot_description, then the samples of tick 0 (once sensors' readers are matched)."""
        self.send(wire.encode_robot_description(self._urdf))
        self._sample(0)

    def _offer(self, key: str, rec: Any) -> None:
        tick = rec.tick if key == "pwm" else rec[0]
        if key == "pwm":
            self.watchdog.kick(tick)
            self.wall_watchdog.arm()
        if self.lock.offer(key, tick, rec):
            self.lock.pump(self._step)
        k = self.lock.next_tick
        self.wall_watchdog.watch(k if not self.lock.done and ("pwm", k) in self.lock.missing() else None)

    def wake_deadline(self) -> float | None:
        return self.wall_watchdog.deadline()

    def on_wake(self) -> None:
        """Wall-clock watchdog: trip once the awaited PWM is late (the lockstep stays intact)."""
        f = self.wall_watchdog.check()
        if f is None:
            return
        self.core.trip(f)
        self.get_logger().error(f"{f.message}: bridges off (freewheel); a late PWM is applied with the bridges off")
        if self.fault_appeared(self.core):
            self.send_diagnostics(self.tick, plant_status(self.core))

    def _step(self, k: int, inp: Mapping[str, Any]) -> None:
        self.tick = k
        if "payload" in inp:
            self.core.set_payload(inp["payload"][1])
        f = self.watchdog.check(k)
        if f is not None:
            self.core.trip(f)
        self.core.advance(k, None if self.core.tripped else inp["pwm"])
        self._sample(k + 1)

    def _sample(self, k: int) -> None:
        self.tick = k
        core = self.core
        self.send(wire.encode_sensors(core.sense(k)))
        if k % JOINT_STATE_TICKS == 0:
            js = core.joint_state()
            self.send(wire.encode_clock(k))
            self.send(wire.encode_joint_states(k, js.q, js.qd, js.tau_link))
            self.send(wire.encode_motor_states(k, js.theta_m, js.omega_m, js.tau_m))
        if self.fault_appeared(core) or k % DIAGNOSTICS_TICKS == 0:
            self.send_diagnostics(k, plant_status(core))
        if k == self.stop_tick:
            self.get_logger().info(f"reached stop_tick {k}")


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
