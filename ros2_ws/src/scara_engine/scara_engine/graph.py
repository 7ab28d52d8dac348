"""The control graph of the paper (Fig. 3): the four units and the plant, composed on their schedules.

``GRAPH`` / ``ORDER`` / ``BLOCKS``: the blocks' declared schedules (scara_common.graph) and the
update order derived from them: plant outputs, main, axis, servo, plant update.
:func:`build_cores` makes the blocks of one run.
"""

from __future__ import annotations

from dataclasses import dataclass

from scara_axis.controller import AxisController
from scara_common.graph import BLOCKS, GRAPH, ORDER
from scara_common.params import RobotParams
from scara_main.controller import MainController
from scara_main.planner import Plan
from scara_plant.plant import Plant
from scara_servo.driver import ServoDriver

__all__ = ["GRAPH", "ORDER", "BLOCKS", "Cores", "build_cores"]


@dataclass
class Cores:
    """The composed blocks of one run."""

    params: RobotParams
    plan: Plan
    main: MainController
    axis: AxisController
    servo: ServoDriver
    plant: Plant

    @property
    def blocks(self) -> tuple[Plant, MainController, AxisController, ServoDriver]:
        """The blocks in ``GRAPH`` order."""
        return (self.plant, self.main, self.axis, self.servo)


def build_cores(params: RobotParams, plan: Plan, *, mode: str = "switched", implementation: str = "fast") -> Cores:
    """Main, axis, servo and plant for a plan: plant at the plan's start, payload of t = 0.

    The axis controller interpolates S_0 from S_-1 = the start position in counts
    (``MainController.initial_counts``, docs/architecture.md step 3).
    """
    main = MainController(params, plan)
    return Cores(
        params=params,
        plan=plan,
        main=main,
        axis=AxisController(params, start_counts=main.initial_counts),
        servo=ServoDriver(params),
        plant=Plant(params, q0=plan.q_start, payload_kg=plan.payload_at(0.0), mode=mode,
                    implementation=implementation),
    )
