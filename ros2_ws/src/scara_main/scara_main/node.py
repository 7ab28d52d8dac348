"""ROS 2 node of the main controller: setpoints every 16 ms, one period ahead of what it measures.

Publishes setpoint 0 (with ``/scara/payload`` and ``/scara/desired_joint_states``) at start-up and
setpoint n+1 when ``/scara/sensors`` of tick 80n has arrived (its input is delayed by one period,
scara_common.graph.MAIN), up to ``stop_tick`` (default: the plan's end tick) (docs/interfaces.md):
never on the critical path. The measured position of sensors 80n is checked against the soft limits
in the step of setpoint n+1 (docs/faults.md). ``/diagnostics`` at its samples k with
k % lcm(80, 500) == 0 and on the sample at which a fault appeared.
"""

from __future__ import annotations

import sys

from scara_ros.host import BlockNode, run_nodes
from scara_ros.params import NodeParameterError, Param, existing_file

from scara_main.controller import from_job_file
from scara_main.job import JobError


class MainNode(BlockNode):
    def __init__(self) -> None:
        super().__init__("scara_main", [
            Param("job", "", "job file (YAML, docs/jobs.md)", existing_file, required=True),
            Param("stop_tick", -1, "last tick of the run (-1: the plan's end tick)",
                  lambda v: None if v >= -1 else "must be >= 0 (or -1)"),
        ])

    def configure(self) -> None:
        try:
            _, self.plan, self.core = from_job_file(self.p["job"], self.robot)
        except JobError as exc:
            raise NodeParameterError(self.get_name(), "job", str(exc)) from None
        self.last_tick = self.core.end_tick if self.p["stop_tick"] < 0 else self.p["stop_tick"]


def main(args: list[str] | None = None) -> int:
    return run_nodes([MainNode], args)


if __name__ == "__main__":
    sys.exit(main())
