"""ROS 2 node of the servo driver: lockstep on /scara/sensors, publishes /scara/pwm every tick.

Tick k runs when ``/scara/sensors`` k has arrived and, if k % 5 == 0, the
``/scara/speed_command`` stamped 8*floor(k/8) (docs/interfaces.md). Outputs:
``/scara/pwm`` k, ``/scara/current_command`` (k % 5 == 0), ``/diagnostics`` (k % 500 == 0).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from scara_common import wire
from scara_common.contract import (
    TOPIC_CURRENT_COMMAND,
    TOPIC_DIAGNOSTICS,
    TOPIC_PWM,
    TOPIC_SENSORS,
    TOPIC_SPEED_COMMAND,
)
from scara_common.timebase import DIAGNOSTICS_TICKS
from scara_ros.lockstep import Input, Lockstep
from scara_ros.node_base import ScaraNode, run_node

from scara_servo.driver import ServoDriver


class ServoNode(ScaraNode):
    def __init__(self) -> None:
        super().__init__("scara_servo", [])
        t = self.robot.timing
        self.core = ServoDriver(self.robot)
        self.lock = Lockstep([Input("sensors"), Input("speed", hold=t.position_ticks, when=t.speed_ticks)])
        for topic in (TOPIC_PWM, TOPIC_CURRENT_COMMAND, TOPIC_DIAGNOSTICS):
            self.publisher(topic)
        self.subscribe(TOPIC_SENSORS, lambda m: self._offer("sensors", wire.decode_sensors(m)))
        self.subscribe(TOPIC_SPEED_COMMAND, lambda m: self._offer("speed", wire.decode_speed_command(m)))

    def _offer(self, key: str, rec: Any) -> None:
        if self.lock.offer(key, rec.tick, rec):
            self.lock.pump(self._step)

    def _step(self, k: int, inp: Mapping[str, Any]) -> None:
        self.tick = k
        cmd = inp.get("speed")
        core = self.core
        self.send(wire.encode_pwm(core.step(k, inp["sensors"], None if cmd is None else cmd.volts)))
        if k % self.robot.timing.speed_ticks == 0:
            self.send(wire.encode_current_command(k, core.speed_rad_s, core.current_command_A))
        if k % DIAGNOSTICS_TICKS == 0:
            self.send_diagnostics(k, core.status())


def main(args: list[str] | None = None) -> int:
    return run_node(ServoNode, args)


if __name__ == "__main__":
    sys.exit(main())
