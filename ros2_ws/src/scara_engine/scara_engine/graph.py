"""The control graph of the paper (Fig. 3): the four units and the plant, composed on their schedules.

``GRAPH`` / ``ORDER`` / ``BLOCKS``: the blocks' declared schedules (scara_common.graph) and the
update order derived from them: plant outputs, main, axis, servo, plant update.
:func:`build_cores` makes the blocks of one run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from scara_axis.controller import AxisController
from scara_common.graph import BLOCKS, GRAPH, ORDER, link_delays, with_link_delays
from scara_common.params import RobotParams
from scara_common.schedule import Schedule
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
    delays: dict[str, int] = field(default_factory=dict)   # link delays, ticks ({"plant.pwm": 2, ...})

    @property
    def schedules(self) -> dict[str, Schedule]:
        """Block name -> its schedule behind the run's link delays (scara_common.graph.with_link_delays)."""
        return with_link_delays(self.delays)

    @property
    def blocks(self) -> tuple[Plant, MainController, AxisController, ServoDriver]:
        """The blocks in ``GRAPH`` order."""
        return (self.plant, self.main, self.axis, self.servo)


def build_cores(params: RobotParams, plan: Plan, *, mode: str = "switched", implementation: str = "fast",
                delays: Mapping[str, int] | None = None) -> Cores:
    """Main, axis, servo and plant for a plan: plant at the plan's start, payload of t = 0;
    ``delays``: the link delays of the run (ticks, scara_common.graph.link_delays; default none).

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
        delays=link_delays(delays),
    )
