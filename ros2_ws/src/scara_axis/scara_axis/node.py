"""ROS 2 node of the axis controller: /scara/speed_command every 8 ticks.

Tick k (k % 8 == 0) runs when ``/scara/sensors`` k and the ``/scara/position_setpoint`` stamped
80 floor(k/80) have arrived (scara_common.graph.AXIS; docs/interfaces.md). Outputs:
``/scara/speed_command`` k (``effort`` = drive enable: 0 once the following-error protection
tripped, docs/faults.md), ``/diagnostics`` at its samples with k % lcm(8, 500) == 0 (every 0.2 s)
and on the sample of a trip.

S_-1, the reference the first setpoint is interpolated from, is the plan's start position:
from ``job`` (``MainController.initial_counts``) if given, else the counts of tick 0.
"""

from __future__ import annotations

import sys

from scara_main.controller import from_job_file
from scara_main.job import JobError
from scara_ros.host import BlockNode, run_nodes
from scara_ros.params import NodeParameterError, Param, existing_file

from scara_axis.controller import AxisController


class AxisNode(BlockNode):
    def __init__(self) -> None:
        super().__init__("scara_axis", [Param("job", "", "job file: S_-1 = its start position", existing_file)])

    def configure(self) -> None:
        start = None
        if self.p["job"]:
            try:
                start = from_job_file(self.p["job"], self.robot)[2].initial_counts
            except JobError as exc:
                raise NodeParameterError(self.get_name(), "job", str(exc)) from None
        self.core = AxisController(self.robot, start_counts=start)


def main(args: list[str] | None = None) -> int:
    return run_nodes([AxisNode], args)


if __name__ == "__main__":
    sys.exit(main())
