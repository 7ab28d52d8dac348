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

from scara_common.faults import INACTIVE, Fault
from scara_ros.host import BlockNode, Host, run_nodes
from scara_ros.managed import add_reset_service
from scara_ros.params import Param
from scara_ros.watchdog import SERVO_TIMEOUT_S, WallWatchdog, check_timeout

from scara_servo.driver import ServoDriver


class ServoNode(BlockNode):
    def __init__(self) -> None:
        super().__init__("scara_servo", [
            Param("watchdog_timeout_s", SERVO_TIMEOUT_S, "wall s without the awaited speed command "
                  "before the driver disables (0: never)", check_timeout),
        ])
        add_reset_service(self)

    def configure(self) -> None:
        self.core = ServoDriver(self.robot)
        self.watchdogs = {"speed_command": WallWatchdog(self.p["watchdog_timeout_s"], "servo", what="speed command")}

    def on_watchdog(self, host: Host, name: str, fault: Fault) -> None:
        """Disable once the awaited speed command is late, then run on without speed commands."""
        self.core.disable(fault)
        self.get_logger().error(f"{fault.message}: driver disabled (PWM off), running on without speed commands")
        host.drop_input("servo", "speed_command")
        self.watchdogs.pop("speed_command", None)
        host.pump()

    def arm(self, host: Host, on: bool) -> None:
        """Activate: PWM again from the next tick; deactivate: PWM off (no fault), the state kept."""
        if on:
            self.core.release()
        else:
            self.core.inhibit()

    def reset_fault(self, host: Host) -> tuple[bool, str]:
        """Clear an overcurrent or I^2t trip once its cause is gone (docs/faults.md)."""
        core = self.core
        if not core.tripped:
            d = core.disabled_by
            if d is not None and d.kind != INACTIVE:
                return False, f"not tripped: disabled by {d.message} (that protection is latched: restart the run)"
            return False, "no protection tripped"
        faults = core.faults
        kinds = {f.kind for f in faults}
        if kinds & {"watchdog", "deadline"}:   # on_watchdog gave the stream up (host.drop_input)
            return False, f"{faults[-1].message}: the speed command stream was given up (restart the run)"
        why = core.trip_cause()
        if why:
            return False, f"{faults[-1].message}: its cause is not gone: {why}"
        cleared = core.clear_trip()
        return True, "cleared " + "; ".join(f.message for f in cleared)


def main(args: list[str] | None = None) -> int:
    return run_nodes([ServoNode], args)


if __name__ == "__main__":
    sys.exit(main())
