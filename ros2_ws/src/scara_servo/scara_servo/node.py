"""ROS 2 node of the servo driver: /scara/pwm every tick, on /scara/sensors and /scara/speed_command.

Tick k runs when ``/scara/sensors`` k and, if k % 5 == 0 or k % 8 == 0, the
``/scara/speed_command`` stamped 8 floor(k/8) have arrived (the block's schedule,
scara_common.graph.SERVO; docs/interfaces.md). Outputs: ``/scara/current_command`` (k % 5 == 0),
``/scara/pwm`` k, ``/diagnostics`` (k % 500 == 0, and on the tick a fault appeared). The drive
enable of the speed command (its ``effort``) is an input of the driver's step.

Wall-clock watchdog (``watchdog_timeout_s``, :class:`scara_ros.watchdog.WallWatchdog`), armed by the
first command: when the sensors of tick k are in but its speed command is ``watchdog_timeout_s``
late, the driver disables itself (PWM off), logs an error, stops needing speed commands and steps
on from tick k with zero output, publishing ``/diagnostics`` (ERROR) at k.
"""

from __future__ import annotations

import sys

from scara_common.faults import Fault
from scara_ros.host import BlockNode, Host, run_nodes
from scara_ros.params import Param
from scara_ros.watchdog import SERVO_TIMEOUT_S, WallWatchdog, check_timeout

from scara_servo.driver import ServoDriver


class ServoNode(BlockNode):
    def __init__(self) -> None:
        super().__init__("scara_servo", [
            Param("watchdog_timeout_s", SERVO_TIMEOUT_S, "wall s without the awaited speed command "
                  "before the driver disables (0: never)", check_timeout),
        ])
        self.core = ServoDriver(self.robot)
        self.watchdogs = {"speed_command": WallWatchdog(self.p["watchdog_timeout_s"], "servo", what="speed command")}

    def on_watchdog(self, host: Host, name: str, fault: Fault) -> None:
        """Disable once the awaited speed command is late, then run on without speed commands."""
        self.core.disable(fault)
        self.get_logger().error(f"{fault.message}: driver disabled (PWM off), running on without speed commands")
        host.drop_input("servo", "speed_command")
        self.watchdogs.pop("speed_command", None)
        host.pump()


def main(args: list[str] | None = None) -> int:
    return run_nodes([ServoNode], args)


if __name__ == "__main__":
    sys.exit(main())
