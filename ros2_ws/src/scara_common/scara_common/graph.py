"""The control graph: the declared schedule of each block, the contract between the units.

Each block (the main controller, the axis controller, the servo driver, the plant) declares here, in
the spirit of Drake's declared periodic updates, its period in ticks, its inputs (topic, hold grid,
the ticks at which each is needed, the link delay) and its outputs with their grids; the block's
class (scara_main.controller.MainController, scara_axis.controller.AxisController,
scara_servo.driver.ServoDriver, scara_plant.plant.Plant) carries it as ``SCHEDULE``. The
declarations live together, below every unit's package, as a ROS interface package does: every
node reads the others' ports from here, and scara_common.schedule derives everything else (update
order, lockstep rules, expected counts, diagnostics grids, stall diagnosis).
"""

from __future__ import annotations

from collections.abc import Mapping

from scara_common.records import (
    TOPIC_CLOCK,
    TOPIC_CURRENT_COMMAND,
    TOPIC_DESIRED,
    TOPIC_ENCODER,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
    TOPIC_SPEED_COMMAND,
)
from scara_common.schedule import Input, Output, Schedule, update_order
from scara_common.timebase import CURRENT_TICKS, JOINT_STATE_TICKS, MAIN_TICKS, POSITION_TICKS, SPEED_TICKS

__all__ = ["MAIN", "AXIS", "SERVO", "PLANT", "GRAPH", "ORDER", "BLOCKS", "readers", "DELAYABLE", "MAX_LINK_DELAY",
           "link_delays", "with_link_delays", "DRIVE", "DRIVE_GRAPH", "DRIVE_REPLACES", "DRIVE_OPTIONAL"]

#: the main controller's schedule: every 16 ms, one period ahead of the measurement it checks (the
#: encoder counts of the previous setpoint tick, a delay of 80 ticks), so it is never on the
#: critical path
MAIN = Schedule(
    block="main", node="scara_main", period=MAIN_TICKS,
    inputs=(Input("encoder", TOPIC_ENCODER, hold=MAIN_TICKS, when=(MAIN_TICKS,), delay=MAIN_TICKS),),
    outputs=(Output(TOPIC_SETPOINT, MAIN_TICKS), Output(TOPIC_PAYLOAD, MAIN_TICKS), Output(TOPIC_DESIRED, MAIN_TICKS)),
    primary=TOPIC_SETPOINT,
)

#: the axis controller's schedule: every 8 ticks, on the encoder counts of its own tick (as the paper's
#: axis card reads its counters every 1.6 ms) and the setpoint of its 16 ms period
AXIS = Schedule(
    block="axis", node="scara_axis", period=POSITION_TICKS,
    inputs=(Input("encoder", TOPIC_ENCODER, hold=POSITION_TICKS, when=(POSITION_TICKS,)),
            Input("setpoint", TOPIC_SETPOINT, hold=MAIN_TICKS, when=(POSITION_TICKS,))),
    outputs=(Output(TOPIC_SPEED_COMMAND, POSITION_TICKS),),
    primary=TOPIC_SPEED_COMMAND,
)

#: the servo driver's schedule: every tick; Sensors(k) and the speed command of tick 8 floor(k/8)
#: at the speed samples (volts) and the axis samples (drive enable)
SERVO = Schedule(
    block="servo", node="scara_servo", period=CURRENT_TICKS,
    inputs=(Input("sensors", TOPIC_SENSORS),
            Input("speed_command", TOPIC_SPEED_COMMAND, hold=POSITION_TICKS, when=(SPEED_TICKS, POSITION_TICKS))),
    outputs=(Output(TOPIC_CURRENT_COMMAND, SPEED_TICKS), Output(TOPIC_PWM, CURRENT_TICKS)),
    primary=TOPIC_PWM,
)

#: the plant's schedule: no direct feedthrough (it publishes from its state Y(t_k): the sensors for the
#: servo every tick, the encoder counts for the controllers every 1.6 ms; then integrates
#: [t_k, t_k+1) with the PWM schedule of k and the payload of the 16 ms period)
PLANT = Schedule(
    block="plant", node="scara_plant", period=CURRENT_TICKS,
    inputs=(Input("pwm", TOPIC_PWM), Input("payload", TOPIC_PAYLOAD, hold=MAIN_TICKS, when=(MAIN_TICKS,))),
    outputs=(Output(TOPIC_ROBOT_DESCRIPTION, 0), Output(TOPIC_SENSORS, CURRENT_TICKS),
             Output(TOPIC_ENCODER, POSITION_TICKS),
             Output(TOPIC_JOINT_STATES, JOINT_STATE_TICKS), Output(TOPIC_MOTOR_STATES, JOINT_STATE_TICKS),
             Output(TOPIC_CLOCK, JOINT_STATE_TICKS)),
    primary=TOPIC_SENSORS, feedthrough=False,
)

#: the blocks, in the order their messages are published at a tick where all run
GRAPH = (PLANT, MAIN, AXIS, SERVO)
#: the update order within a tick derived from the declarations
ORDER = update_order(GRAPH)
#: block name -> its schedule
BLOCKS = {s.block: s for s in GRAPH}


#: the drive boundary (docs/interfaces.md, "Hardware drivers"): a hardware drive (the paper's
#: commercial servo amplifier next to the motor) stands in for the servo AND the plant. It takes the
#: axis controller's speed command of tick k (volts and drive enable, hold 8) for [t_k, t_k+8) and
#: returns the encoder counts at the axis period and /clock; the composed servo+plant
#: (``--compose servo,plant``) is the emulated drive behind the same topics. /scara/payload is
#: information only (subscribed, never waited for); what else it may publish: DRIVE_OPTIONAL.
DRIVE = Schedule(
    block="drive", node="scara_drive", period=CURRENT_TICKS,
    inputs=(Input("speed_command", TOPIC_SPEED_COMMAND, hold=POSITION_TICKS, when=(POSITION_TICKS,)),),
    outputs=(Output(TOPIC_ENCODER, POSITION_TICKS), Output(TOPIC_CLOCK, JOINT_STATE_TICKS)),
    primary=TOPIC_ENCODER, feedthrough=False, diagnostics=False,
)
#: the blocks a drive replaces
DRIVE_REPLACES = ("servo", "plant")
#: what a drive may publish besides DRIVE's outputs (summary.json and the report use them when present)
DRIVE_OPTIONAL = (TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_ROBOT_DESCRIPTION)
#: the graph of a run against an external drive (expected counts, stall diagnosis)
DRIVE_GRAPH = (DRIVE, MAIN, AXIS)


def readers(topic: str, *, besides: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Nodes of the graph whose block reads ``topic`` (excluding the blocks named in ``besides``)."""
    return tuple(s.node for s in GRAPH if s.block not in besides and any(i.topic == topic for i in s.inputs))


#: the command links that may carry a fixed delay (ticks; the receiving node's ``link_delay_ticks``):
#: a command computed from the samples of tick k takes effect at tick k + d. The measurement links
#: (sensors, encoder) carry none: in real time they trigger their readers, which act on arrival;
#: the setpoint and payload links need none (main works one 16 ms period ahead of its measurement).
DELAYABLE = {"plant": ("pwm",), "servo": ("speed_command",)}
#: the largest link delay (ticks; 16 ms): the compiled runner's rings hold that much history
MAX_LINK_DELAY = MAIN_TICKS


def link_delays(spec: Mapping[str, object] | None) -> dict[str, int]:
    """``{"plant.pwm": 2, ...}`` checked: known delayable inputs, integers in [0, MAX_LINK_DELAY];
    raises ValueError naming the key and the reason. Zero delays are dropped."""
    out: dict[str, int] = {}
    known = [f"{b}.{i}" for b, ins in DELAYABLE.items() for i in ins]
    for key, v in dict(spec or {}).items():
        if key not in known:
            raise ValueError(f"link delay {key!r}: not a delayable input (one of {', '.join(known)})")
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_LINK_DELAY:
            raise ValueError(f"link delay {key}: must be an integer number of ticks in 0..{MAX_LINK_DELAY}, got {v!r}")
        if v:
            out[key] = v
    return out


def with_link_delays(spec: Mapping[str, object] | None) -> dict[str, Schedule]:
    """Block name -> its schedule behind the link delays ``spec`` (:func:`link_delays`)."""
    delays = link_delays(spec)
    out = {}
    for s in GRAPH:
        mine = {k.split(".", 1)[1]: v for k, v in delays.items() if k.split(".", 1)[0] == s.block}
        out[s.block] = s.with_delays(mine) if mine else s
    return out
