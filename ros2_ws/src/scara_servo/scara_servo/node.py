"""ROS 2 node of the servo driver: lockstep on /scara/sensors, publishes /scara/pwm every tick.

Tick k runs when ``/scara/sensors`` k has arrived and, if k % 5 == 0, the
``/scara/speed_command`` stamped 8*floor(k/8) (docs/interfaces.md). Outputs:
``/scara/pwm`` k, ``/scara/current_command`` (k % 5 == 0), ``/diagnostics`` (k % 500 == 0, and
on the tick a fault appeared).

Faults (docs/faults.md): the speed command of every axis tick (k % 8 == 0) is also needed at
that tick for its drive-enable flag: ``enabled`` False disables the driver (PWM off) before it
steps tick k, as in the in-process engine. A speed-command tick watchdog (``protection.watchdog_ms``)
is kicked by every command and checked every tick; in strict lockstep it cannot expire (a
missing command blocks the node), it matters for a driver allowed to run on without one.
The wall-clock watchdog (``watchdog_timeout_s``, :class:`scara_ros.watchdog.WallWatchdog`) is
armed by the first command; when the sensors of tick k are in but its speed command is
``watchdog_timeout_s`` late, the driver disables itself (``core.disable(fault)``: PWM off), logs
an error, stops needing speed commands (``Lockstep.drop``) and steps on from tick k with zero
output, publishing ``/diagnostics`` (ERROR) at k.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from scara_common import msgfields as wire
from scara_common.faults import Watchdog
from scara_common.records import (
    TOPIC_CURRENT_COMMAND,
    TOPIC_DIAGNOSTICS,
    TOPIC_PWM,
    TOPIC_SENSORS,
    TOPIC_SPEED_COMMAND,
)
from scara_common.timebase import DIAGNOSTICS_TICKS
from scara_ros import rclpy_msgs as convert
from scara_ros.lockstep import Input, Lockstep
from scara_ros.node_base import ScaraNode, run_node
from scara_ros.params import Param
from scara_ros.watchdog import SERVO_TIMEOUT_S, WallWatchdog, check_timeout

from scara_servo.driver import ServoDriver


class ServoNode(ScaraNode):
    def __init__(self) -> None:
        super().__init__("scara_servo", [
            Param("watchdog_timeout_s", SERVO_TIMEOUT_S, "wall s without the awaited speed command "
                  "before the driver disables (0: never)", check_timeout),
        ])
        t = self.robot.timing
        self.core = ServoDriver(self.robot)
        self.watchdog = Watchdog(self.robot.protection.servo_watchdog_ticks, "servo", what="speed command")
        self.wall_watchdog = WallWatchdog(self.p["watchdog_timeout_s"], "servo", what="speed command")
        self.lock = Lockstep([Input("sensors"), Input("speed", hold=t.position_ticks, when=t.speed_ticks),
                              Input("enable", hold=t.position_ticks, when=t.position_ticks)])
        for topic in (TOPIC_PWM, TOPIC_CURRENT_COMMAND, TOPIC_DIAGNOSTICS):
            self.publisher(topic)
        self.subscribe(TOPIC_SENSORS, lambda b: self._offer("sensors", convert.sensors_from_cdr(b)), raw=True)
        self.subscribe(TOPIC_SPEED_COMMAND, self._on_speed)

    def _on_speed(self, msg: Any) -> None:
        cmd = wire.decode_speed_command(msg)
        self.watchdog.kick(cmd.tick)
        self.wall_watchdog.arm()
        used = self.lock.offer("enable", cmd.tick, cmd)
        self._offer("speed", cmd, pump=used)

    def _offer(self, key: str, rec: Any, *, pump: bool = False) -> None:
        if self.lock.offer(key, rec.tick, rec) or pump:
            self.lock.pump(self._step)
        miss = self.lock.missing()
        waiting = bool(miss) and all(key in ("speed", "enable") for key, _ in miss)   # sensors are in
        self.wall_watchdog.watch(self.lock.next_tick if waiting else None)

    def wake_deadline(self) -> float | None:
        return self.wall_watchdog.deadline()

    def on_wake(self) -> None:
        """Wall-clock watchdog: disable once the awaited speed command is late, then run on without."""
        f = self.wall_watchdog.check()
        if f is None:
            return
        self.core.disable(f)
        self.get_logger().error(f"{f.message}: driver disabled (PWM off), running on without speed commands")
        self.lock.drop("speed")
        self.lock.drop("enable")
        self.lock.pump(self._step)

    def _step(self, k: int, inp: Mapping[str, Any]) -> None:
        self.tick = k
        cmd = inp.get("speed")
        core = self.core
        en = inp.get("enable")
        if en is not None and not en.enabled and not core.safe_state:
            core.disable()          # the axis controller tripped: PWM off from this tick
        f = self.watchdog.check(k)
        if f is not None:
            core.disable(f)
        self.send(wire.encode_pwm(core.step(k, inp["sensors"], None if cmd is None else cmd.volts)))
        if k % self.robot.timing.speed_ticks == 0:
            self.send(wire.encode_current_command(k, core.speed_rad_s, core.current_command_A))
        if self.fault_appeared(core) or k % DIAGNOSTICS_TICKS == 0:
            self.send_diagnostics(k, core.status())


def main(args: list[str] | None = None) -> int:
    return run_node(ServoNode, args)


if __name__ == "__main__":
    sys.exit(main())
