"""ROS 2 node of the main controller: setpoints one 16 ms period ahead, paced by /scara/sensors.

Publishes setpoint 0 (with ``/scara/payload`` and ``/scara/desired_joint_states``) at
start-up and setpoint n+1 when ``/scara/sensors`` of tick 80n arrives, up to ``stop_tick``
(default: the plan's end tick) (docs/interfaces.md): never on the critical path. Before setpoint
n+1 the measured position of sensors 80n is checked against the soft limits
(``check_measured``, docs/faults.md). ``/diagnostics`` at its samples k with
k % lcm(80, 500) == 0 and on the sample at which a fault appeared.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

from scara_common import msgfields as wire
from scara_common.kinematics import counts_to_joint
from scara_common.records import TOPIC_DESIRED, TOPIC_DIAGNOSTICS, TOPIC_PAYLOAD, TOPIC_SENSORS, TOPIC_SETPOINT
from scara_common.timebase import DIAGNOSTICS_TICKS
from scara_ros import rclpy_msgs as convert
from scara_ros.lockstep import Input, Lockstep
from scara_ros.node_base import ScaraNode, run_node
from scara_ros.params import NodeParameterError, Param, existing_file

from scara_main.controller import from_job_file
from scara_main.job import JobError


class MainNode(ScaraNode):
    def __init__(self) -> None:
        super().__init__("scara_main", [
            Param("job", "", "job file (YAML, docs/jobs.md)", existing_file, required=True),
            Param("stop_tick", -1, "last tick of the run (-1: the plan's end tick)",
                  lambda v: None if v >= -1 else "must be >= 0 (or -1)"),
        ])
        try:
            _, self.plan, self.core = from_job_file(self.p["job"], self.robot)
        except JobError as exc:
            raise NodeParameterError(self.get_name(), "job", str(exc)) from None
        p = self.robot.timing.main_ticks
        self.diag_ticks = math.lcm(p, DIAGNOSTICS_TICKS)
        stop = self.core.end_tick if self.p["stop_tick"] < 0 else self.p["stop_tick"]
        self.lock = Lockstep([Input("sensors")], period=p, last=stop - stop % p - p)
        for topic in (TOPIC_SETPOINT, TOPIC_PAYLOAD, TOPIC_DESIRED, TOPIC_DIAGNOSTICS):
            self.publisher(topic)
        self.subscribe(TOPIC_SENSORS, self._on_sensors, raw=True)

    def start(self) -> None:
        """Setpoint 0 (once its reader is matched)."""
        self._publish(0)

    def _on_sensors(self, data: bytes) -> None:
        k = convert.cdr_stamp_tick(data)
        if k is not None and k % self.lock.period:   # only every 80th sample paces the main controller
            return
        s = convert.sensors_from_cdr(data)
        if self.lock.offer("sensors", s.tick, s):
            self.lock.pump(self._step)

    def _step(self, k: int, inp: Mapping[str, Any]) -> None:
        if not self.core.safe_state:
            self.core.check_measured(k, counts_to_joint(self.robot, inp["sensors"].counts))
        self._publish(k + self.robot.timing.main_ticks)

    def _publish(self, k: int) -> None:
        self.tick = k
        sp = self.core.step(k)
        self.send(wire.encode_setpoint(sp))
        self.send(wire.encode_payload(sp))
        self.send(wire.encode_desired(sp))
        if self.fault_appeared(self.core) or k % self.diag_ticks == 0:
            self.send_diagnostics(k, self.core.status())


def main(args: list[str] | None = None) -> int:
    return run_node(MainNode, args)


if __name__ == "__main__":
    sys.exit(main())
