"""Data exchanged across unit boundaries, and the topic names that carry it.

These frozen records are what the cores take and return; the nodes translate them
to and from ROS messages (layouts in docs/interfaces.md), the in-process engine
records them directly. Integer quantities are Python ints.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from scara_common.params import JOINT_NAMES

__all__ = [
    "JOINT_NAMES",
    "Sensors",
    "PwmSchedule",
    "SpeedCommand",
    "Setpoint",
    "Payload",
    "BRIDGE_ROWS",
    "ROW_INDEX",
    "row_code",
    "TOPIC_SETPOINT",
    "TOPIC_PAYLOAD",
    "TOPIC_SPEED_COMMAND",
    "TOPIC_PWM",
    "TOPIC_SENSORS",
    "TOPIC_ENCODER",
    "Encoder",
    "TOPIC_CLOCK",
    "TOPIC_JOINT_STATES",
    "TOPIC_MOTOR_STATES",
    "TOPIC_DESIRED",
    "TOPIC_CURRENT_COMMAND",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_ROBOT_DESCRIPTION",
]

TOPIC_SETPOINT = "/scara/position_setpoint"
TOPIC_PAYLOAD = "/scara/payload"
TOPIC_SPEED_COMMAND = "/scara/speed_command"
TOPIC_PWM = "/scara/pwm"
TOPIC_SENSORS = "/scara/sensors"
TOPIC_ENCODER = "/scara/encoder"
TOPIC_CLOCK = "/clock"
TOPIC_JOINT_STATES = "/scara/joint_states"
TOPIC_MOTOR_STATES = "/scara/motor_states"
TOPIC_DESIRED = "/scara/desired_joint_states"
TOPIC_CURRENT_COMMAND = "/scara/current_command"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"


@dataclass(frozen=True)
class Sensors:
    """What the drive electronics sense at tick ``tick`` (plant -> servo, axis)."""

    tick: int
    counts: tuple[int, int, int, int]        # encoder counts, quadrature x4, 0 at joint zero
    current_adc: tuple[int, int, int, int]   # armature-current A/D codes


#: The 81 bridge-state rows of four motors (each -1, 0, +1), in the order of their row code:
#: ``row_code(r) = 27 (r0 + 1) + 9 (r1 + 1) + 3 (r2 + 1) + (r3 + 1)``.
BRIDGE_ROWS: tuple[tuple[int, int, int, int], ...] = tuple(itertools.product((-1, 0, 1), repeat=4))  # type: ignore[assignment]
#: row -> its code (raises KeyError for anything that is not a valid row)
ROW_INDEX: dict[tuple[int, ...], int] = {r: j for j, r in enumerate(BRIDGE_ROWS)}


def row_code(row: tuple[int, ...]) -> int:
    """Code 0..80 of a bridge-state row (KeyError if it is not four states in -1, 0, +1)."""
    return ROW_INDEX[row]


@dataclass(frozen=True)
class Encoder:
    """The encoder counts at ``tick`` as the axis card reads them every 1.6 ms (plant -> axis, main)."""

    tick: int
    counts: tuple[int, int, int, int]   # quadrature x4, 0 at joint zero


@dataclass(frozen=True)
class PwmSchedule:
    """Switching command of the 0.2 ms period starting at ``tick`` (servo -> plant).

    ``starts_ns[j]`` is the start of fine time interval j as an offset from the tick
    (``starts_ns[0] == 0``, strictly increasing, all < TICK_NS); ``states[j][i]`` is the
    H-bridge state of motor i during it: +1 (+DCV), 0 (freewheel, 0 V), -1 (-DCV).
    ``duty`` is the commanded duty per motor in [-1, 1] (analysis only).
    ``codes``: the row code of each ``states[j]`` (:func:`row_code`) when the producer has
    validated the schedule (the PWM generator, the message decoder); None otherwise. Not part of
    the value (equality ignores it).
    """

    tick: int
    starts_ns: tuple[int, ...]
    states: tuple[tuple[int, int, int, int], ...]
    duty: tuple[float, float, float, float]
    codes: tuple[int, ...] | None = field(default=None, compare=False)


@dataclass(frozen=True)
class SpeedCommand:
    """Axis controller D/A output at ``tick`` (axis -> servo): code and analog volts.

    ``enabled`` is False once the axis controller has tripped (docs/faults.md): the servo
    driver must then be disabled (PWM off).
    """

    tick: int
    da_code: tuple[int, int, int, int]
    volts: tuple[float, float, float, float]
    enabled: bool = True


@dataclass(frozen=True)
class Setpoint:
    """Main controller output at ``tick`` (k % 80 == 0) (main -> axis, plant).

    ``counts``: target encoder counts for the end of the 16 ms period starting at ``tick``.
    ``q_des``/``qd_des``: the plan at ``tick`` in SI (analysis). ``payload_kg``: held mass.
    """

    tick: int
    counts: tuple[int, int, int, int]
    payload_kg: float
    q_des: tuple[float, float, float, float]
    qd_des: tuple[float, float, float, float]


@dataclass(frozen=True)
class Payload:
    """The payload (kg) held from ``tick`` on (main -> plant, every 16 ms)."""

    tick: int
    kg: float
