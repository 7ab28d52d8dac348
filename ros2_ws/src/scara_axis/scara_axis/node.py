"""ROS 2 node of the axis controller: lockstep on /scara/sensors, /scara/speed_command every 8 ticks.

Tick k (k % 8 == 0) runs when ``/scara/sensors`` k and the ``/scara/position_setpoint``
stamped 80*floor(k/80) have arrived (docs/interfaces.md). Outputs: ``/scara/speed_command``
k (``effort`` = drive enable: 0 once the following-error protection tripped, docs/faults.md),
``/diagnostics`` at its samples with k % lcm(8, 500) == 0 (every 0.2 s) and on the sample of a trip.

S_-1, the reference the first setpoint is interpolated from, is the plan's start position:
from ``job`` (``MainController.initial_counts``) if given, else the counts of tick 0.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

from scara_common import msgfields as wire
from scara_common.records import TOPIC_DIAGNOSTICS, TOPIC_SENSORS, TOPIC_SETPOINT, TOPIC_SPEED_COMMAND
from scara_common.timebase import DIAGNOSTICS_TICKS
from scara_main.controller import from_job_file
from scara_main.job import JobError
from scara_ros import rclpy_msgs as convert
from scara_ros.lockstep import Input, Lockstep
from scara_ros.node_base import ScaraNode, run_node
from scara_ros.params import NodeParameterError, Param, existing_file

from scara_axis.controller import AxisController


class AxisNode(ScaraNode):
    def __init__(self) -> None:
        super().__init__("scara_axis", [Param("job", "", "job file: S_-1 = its start position", existing_file)])
        t = self.robot.timing
        start = None
        if self.p["job"]:
            try:
                start = from_job_file(self.p["job"], self.robot)[2].initial_counts
            except JobError as exc:
                raise NodeParameterError(self.get_name(), "job", str(exc)) from None
        self.core = AxisController(self.robot, start_counts=start)
        self.diag_ticks = math.lcm(t.position_ticks, DIAGNOSTICS_TICKS)
        self.lock = Lockstep([Input("sensors"), Input("setpoint", hold=t.main_ticks)], period=t.position_ticks)
        for topic in (TOPIC_SPEED_COMMAND, TOPIC_DIAGNOSTICS):
            self.publisher(topic)
        self.subscribe(TOPIC_SENSORS, self._on_sensors, raw=True)
        self.subscribe(TOPIC_SETPOINT, lambda m: self._offer("setpoint", wire.decode_setpoint(m)))

    def _on_sensors(self, data: bytes) -> None:
        k = convert.cdr_stamp_tick(data)
        if k is None or k % self.lock.period == 0:   # only every 8th sample is used (off-grid: decode raises)
            self._offer("sensors", convert.sensors_from_cdr(data))

    def _offer(self, key: str, rec: Any) -> None:
        if self.lock.offer(key, rec.tick, rec):
            self.lock.pump(self._step)

    def _step(self, k: int, inp: Mapping[str, Any]) -> None:
        self.tick = k
        sp = inp["setpoint"] if k % self.robot.timing.main_ticks == 0 else None
        self.send(wire.encode_speed_command(self.core.step(k, inp["sensors"].counts, sp)))
        if self.fault_appeared(self.core) or k % self.diag_ticks == 0:
            self.send_diagnostics(k, self.core.status())


def main(args: list[str] | None = None) -> int:
    return run_node(AxisNode, args)


if __name__ == "__main__":
    sys.exit(main())
