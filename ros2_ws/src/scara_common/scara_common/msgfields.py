"""Canonical wire format: contract records <-> ROS message fields, as plain Python data.

ROS-free. Every message either engine publishes is built here, once, so the in-process
engine and the ROS graph produce the same Python float values (layouts:
docs/interfaces.md). A :class:`WireMsg` holds the topic, the ROS type name, the bag log
time and ``fields``: nested dicts/lists that mirror the ROS message structure exactly
(field names as in the ``.msg`` files), so one generic recursive conversion turns them
into rclpy or rosbags message objects::

    header           {"stamp": {"sec": int, "nanosec": int}, "frame_id": ""}
    builtin Time     {"sec": int, "nanosec": int}        (also Duration, e.g. time_from_start)
    float64[]        list[float]                          (Python floats, never numpy scalars)
    sequences of messages   list[dict]

Integers (encoder counts, converter codes, bridge states) travel as ``float(int)``
(exact for |n| < 2^53); decoders check integrality and the tick grid and raise
``ValueError`` with the topic and field. Decoders accept any sequence type for arrays
(list, tuple, array.array, numpy) and ``header.stamp`` as a dict or an object with
``sec``/``nanosec`` attributes.

**Bag log time** (both engines, rule in one place, :func:`log_time_ns`): the log time of
every recorded message is its header stamp; ``/clock``: its clock value;
``/robot_description``: 0.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from scara_common.records import BRIDGE_ROWS as _ROWS
from scara_common.records import (
    JOINT_NAMES,
    TOPIC_CLOCK,
    TOPIC_CURRENT_COMMAND,
    TOPIC_DESIRED,
    TOPIC_DIAGNOSTICS,
    TOPIC_ENCODER,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
    TOPIC_SPEED_COMMAND,
    Encoder,
    Payload,
    PwmSchedule,
    Sensors,
    Setpoint,
    SpeedCommand,
)
from scara_common.timebase import TICK_NS

__all__ = [
    "WireMsg",
    "DiagStatus",
    "JOINT_STATE",
    "JOINT_TRAJECTORY",
    "CLOCK",
    "DIAGNOSTIC_ARRAY",
    "STRING",
    "TOPIC_TYPES",
    "MAX_EXACT_INT",
    "MAX_FTI",
    "PAYLOAD_NAME",
    "LEVEL_OK",
    "LEVEL_WARN",
    "LEVEL_ERROR",
    "LEVEL_STALE",
    "BRIDGE_ROWS",
    "canonical_row",
    "log_time_ns",
    "stamp_fields",
    "stamp_ns_of",
    "encode_setpoint",
    "decode_setpoint",
    "encode_payload",
    "decode_payload",
    "encode_desired",
    "decode_desired",
    "encode_speed_command",
    "decode_speed_command",
    "encode_pwm",
    "decode_pwm",
    "encode_sensors",
    "decode_sensors",
    "encode_encoder",
    "decode_encoder",
    "encode_clock",
    "decode_clock",
    "encode_joint_states",
    "encode_motor_states",
    "decode_joint_state_si",
    "encode_current_command",
    "decode_current_command",
    "encode_diagnostics",
    "decode_diagnostics",
    "status_from_mapping",
    "encode_node_diagnostics",
    "NODE_MAIN",
    "NODE_AXIS",
    "NODE_SERVO",
    "NODE_PLANT",
    "encode_robot_description",
    "decode_robot_description",
    "encode",
    "DECODERS",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
CLOCK = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
STRING = "std_msgs/msg/String"

#: Every topic of docs/interfaces.md and its ROS type.
TOPIC_TYPES: dict[str, str] = {
    TOPIC_SETPOINT: JOINT_STATE,
    TOPIC_PAYLOAD: JOINT_STATE,
    TOPIC_SPEED_COMMAND: JOINT_STATE,
    TOPIC_PWM: JOINT_TRAJECTORY,
    TOPIC_SENSORS: JOINT_STATE,
    TOPIC_ENCODER: JOINT_STATE,
    TOPIC_CLOCK: CLOCK,
    TOPIC_JOINT_STATES: JOINT_STATE,
    TOPIC_MOTOR_STATES: JOINT_STATE,
    TOPIC_DESIRED: JOINT_STATE,
    TOPIC_CURRENT_COMMAND: JOINT_STATE,
    TOPIC_DIAGNOSTICS: DIAGNOSTIC_ARRAY,
    TOPIC_ROBOT_DESCRIPTION: STRING,
}

MAX_EXACT_INT = 2**53  # |n| < 2^53 is exact in float64
MAX_FTI = 17           # 4n + 1 fine time intervals for n = 4 motors (Fig. 5)
PAYLOAD_NAME = "payload"
NS_PER_S = 1_000_000_000

# Node names: DiagnosticStatus.name of each unit's /diagnostics (one DiagnosticArray per node)
NODE_MAIN, NODE_AXIS, NODE_SERVO, NODE_PLANT = "scara_main", "scara_axis", "scara_servo", "scara_plant"

# diagnostic_msgs/DiagnosticStatus levels (byte)
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR, LEVEL_STALE = 0, 1, 2, 3

#: The 81 valid bridge-state rows (4 motors, each -1, 0, +1) as canonical tuple objects.
#: A producer that returns these very objects (scara_servo.pwm) lets consumers validate a row
#: by identity (``BRIDGE_ROWS.get(row) is row``) instead of element by element; any other
#: row (lists, numpy, bools, equal but distinct tuples) takes the full check.
BRIDGE_ROWS: dict[tuple[int, ...], tuple[int, ...]] = {r: r for r in _ROWS}
_ROW_FLOATS: dict[int, list[float]] = {id(r): [float(b) for b in r] for r in BRIDGE_ROWS}


def _is_canonical(row: Any) -> bool:
    try:
        return BRIDGE_ROWS.get(row) is row
    except TypeError:   # unhashable: not a canonical row
        return False


def canonical_row(row: Sequence[int]) -> tuple[int, ...]:
    """The canonical :data:`BRIDGE_ROWS` object equal to ``row`` (KeyError if it is not a valid row)."""
    return BRIDGE_ROWS[tuple(row)]


@dataclass(frozen=True)
class WireMsg:
    """One message: ``topic``, ROS ``msgtype``, bag log time ``stamp_ns`` (int ns), ``fields``."""

    topic: str
    msgtype: str
    stamp_ns: int
    fields: dict[str, Any] = field(compare=True)


@dataclass(frozen=True)
class DiagStatus:
    """One diagnostic_msgs/DiagnosticStatus. ``values``: (key, value) string pairs."""

    name: str
    level: int = LEVEL_OK
    message: str = ""
    hardware_id: str = "scara"
    values: tuple[tuple[str, str], ...] = ()


# --------------------------------------------------------------------------- helpers


def stamp_fields(ns: int) -> dict[str, int]:
    """builtin_interfaces/Time (or Duration) fields of a non-negative integer-ns time."""
    if isinstance(ns, bool) or not isinstance(ns, int):
        raise ValueError(f"time must be an integer number of ns, got {ns!r}")
    if ns < 0:
        raise ValueError(f"time must not be negative, got {ns} ns")
    sec, nanosec = divmod(ns, NS_PER_S)
    return {"sec": sec, "nanosec": nanosec}


def _header(tick: int) -> dict[str, Any]:
    if tick.__class__ is int and tick >= 0:   # fast path of _tick + stamp_fields
        sec, nanosec = divmod(tick * TICK_NS, NS_PER_S)
        return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": ""}
    return {"stamp": stamp_fields(_tick(tick) * TICK_NS), "frame_id": ""}


def _tick(tick: Any) -> int:
    if isinstance(tick, bool) or not isinstance(tick, int):
        raise ValueError(f"tick must be an int, got {tick!r}")
    if tick < 0:
        raise ValueError(f"tick must not be negative, got {tick}")
    return tick


def _get(obj: Any, key: str) -> Any:
    if isinstance(obj, Mapping):
        return obj[key]
    return getattr(obj, key)


def stamp_ns_of(t: Any, what: str = "stamp") -> int:
    """Integer ns of a Time/Duration given as a dict or an object with sec/nanosec."""
    sec, nanosec = _get(t, "sec"), _get(t, "nanosec")
    for name, v in (("sec", sec), ("nanosec", nanosec)):
        if isinstance(v, bool) or not isinstance(v, int) and not (hasattr(v, "__index__")):
            raise ValueError(f"{what}.{name} must be an integer, got {v!r}")
    sec, nanosec = int(sec), int(nanosec)
    if not 0 <= nanosec < NS_PER_S:
        raise ValueError(f"{what}.nanosec must be in [0, 1e9), got {nanosec}")
    return sec * NS_PER_S + nanosec


def _tick_of_header(fields: Mapping[str, Any], topic: str) -> int:
    ns = stamp_ns_of(_get(_get(fields, "header"), "stamp"), f"{topic}: header.stamp")
    return _tick_of_ns(ns, topic)


def _tick_of_ns(ns: int, topic: str) -> int:
    tick, rem = divmod(ns, TICK_NS)
    if rem or ns < 0:
        raise ValueError(f"{topic}: stamp {ns} ns is not on the {TICK_NS} ns tick grid")
    return tick


def _int_to_float(n: Any, what: str) -> float:
    if isinstance(n, bool) or not hasattr(n, "__index__"):
        raise ValueError(f"{what}: integer expected, got {n!r}")
    n = int(n)
    if abs(n) >= MAX_EXACT_INT:
        raise ValueError(f"{what}: |{n}| >= 2^53 is not exact in float64")
    return float(n)


def _float_to_int(x: Any, what: str) -> int:
    x = float(x)
    if not math.isfinite(x) or x != math.floor(x):
        raise ValueError(f"{what}: integer expected, got {x!r}")
    if abs(x) >= MAX_EXACT_INT:
        raise ValueError(f"{what}: |{x}| >= 2^53 is not an exact integer in float64")
    return int(x)


def _ints_to_floats(values: Iterable[Any], what: str) -> list[float]:
    """``[_int_to_float(v, f"{what}[{i}]") ...]``; the message is only built for a bad value."""
    out = []
    for v in values:
        if v.__class__ is int and -MAX_EXACT_INT < v < MAX_EXACT_INT:
            out.append(float(v))
        else:
            out.append(_int_to_float(v, f"{what}[{len(out)}]"))
    return out


def _floats(values: Iterable[Any], what: str, n: int | None = None) -> list[float]:
    out = [float(v) for v in values]
    if n is not None and len(out) != n:
        raise ValueError(f"{what}: expected {n} values, got {len(out)}")
    return out


def _ints_from(values: Sequence[Any], what: str, n: int) -> tuple[int, ...]:
    vals = list(values)
    if len(vals) != n:
        raise ValueError(f"{what}: expected {n} values, got {len(vals)}")
    return tuple(_float_to_int(v, f"{what}[{i}]") for i, v in enumerate(vals))


def _check_names(fields: Mapping[str, Any], topic: str, expected: Sequence[str] = JOINT_NAMES) -> None:
    names = list(_get(fields, "name"))
    if names != list(expected):
        raise ValueError(f"{topic}: name must be {list(expected)}, got {names}")


def _stamped_floats(fields: Mapping[str, Any], topic: str, *arrays: str) -> tuple[Any, ...]:
    """(tick, one 4-tuple of floats per named array) of a four-joint JointState of ``topic``."""
    _check_names(fields, topic)
    tick = _tick_of_header(fields, topic)
    return (tick, *(tuple(_floats(_get(fields, a), f"{topic}.{a}", 4)) for a in arrays))


def _joint_state(topic: str, tick: int, names: Sequence[str], position: Iterable[Any] = (),
                 velocity: Iterable[Any] = (), effort: Iterable[Any] = ()) -> WireMsg:
    tick = _tick(tick)
    n = len(names)
    fields = {
        "header": _header(tick),
        "name": list(names),
        "position": _floats(position, f"{topic}.position"),
        "velocity": _floats(velocity, f"{topic}.velocity"),
        "effort": _floats(effort, f"{topic}.effort"),
    }
    for key in ("position", "velocity", "effort"):
        if fields[key] and len(fields[key]) != n:
            raise ValueError(f"{topic}.{key}: expected {n} values, got {len(fields[key])}")
    return WireMsg(topic, JOINT_STATE, tick * TICK_NS, fields)


def _si4(values: Iterable[Any], what: str) -> list[float]:
    out = _floats(values, what, 4)
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise ValueError(f"{what}[{i}]: must be finite, got {v!r}")
    return out


def log_time_ns(msg: WireMsg) -> int:
    """Bag log time of a message: header stamp; /clock: clock value; /robot_description: 0."""
    f = msg.fields
    if msg.msgtype == STRING:
        return 0
    if msg.msgtype == CLOCK:
        return stamp_ns_of(_get(f, "clock"), f"{msg.topic}: clock")
    return stamp_ns_of(_get(_get(f, "header"), "stamp"), f"{msg.topic}: header.stamp")


# --------------------------------------------------------------------------- main controller


def encode_setpoint(sp: Setpoint) -> WireMsg:
    """/scara/position_setpoint: ``position[i]`` = target encoder count S_n (integer)."""
    pos = _ints_to_floats(sp.counts, f"{TOPIC_SETPOINT}.position")
    if len(pos) != 4:
        raise ValueError(f"{TOPIC_SETPOINT}: expected 4 counts, got {len(pos)}")
    return _joint_state(TOPIC_SETPOINT, sp.tick, JOINT_NAMES, pos)


def decode_setpoint(fields: Mapping[str, Any], *, payload_kg: float = math.nan,
                    q_des: Sequence[float] | None = None, qd_des: Sequence[float] | None = None) -> Setpoint:
    """Setpoint from /scara/position_setpoint fields.

    The topic carries only the counts; ``payload_kg``, ``q_des``, ``qd_des`` (from
    /scara/payload and /scara/desired_joint_states) are NaN unless given.
    """
    _check_names(fields, TOPIC_SETPOINT)
    tick = _tick_of_header(fields, TOPIC_SETPOINT)
    counts = _ints_from(_get(fields, "position"), f"{TOPIC_SETPOINT}.position", 4)
    nan4 = (math.nan,) * 4
    return Setpoint(
        tick,
        counts,  # type: ignore[arg-type]
        float(payload_kg),
        tuple(float(x) for x in q_des) if q_des is not None else nan4,  # type: ignore[arg-type]
        tuple(float(x) for x in qd_des) if qd_des is not None else nan4,  # type: ignore[arg-type]
    )


def encode_payload(pl: Payload) -> WireMsg:
    """/scara/payload: ``name = ["payload"]``, ``position = [mass_kg]``."""
    kg = float(pl.kg)
    if not (math.isfinite(kg) and kg >= 0.0):
        raise ValueError(f"{TOPIC_PAYLOAD}: payload must be a finite mass >= 0 kg, got {kg!r}")
    return _joint_state(TOPIC_PAYLOAD, pl.tick, (PAYLOAD_NAME,), [kg])


def decode_payload(fields: Mapping[str, Any]) -> Payload:
    """Payload(tick, kg) from /scara/payload fields."""
    _check_names(fields, TOPIC_PAYLOAD, (PAYLOAD_NAME,))
    tick = _tick_of_header(fields, TOPIC_PAYLOAD)
    (kg,) = _floats(_get(fields, "position"), f"{TOPIC_PAYLOAD}.position", 1)
    if not (math.isfinite(kg) and kg >= 0.0):
        raise ValueError(f"{TOPIC_PAYLOAD}: payload must be a finite mass >= 0 kg, got {kg!r}")
    return Payload(tick, kg)


def encode_desired(sp: Setpoint) -> WireMsg:
    """/scara/desired_joint_states: the plan at the stamp, ``position`` rad/m, ``velocity`` rad/s, m/s."""
    return _joint_state(TOPIC_DESIRED, sp.tick, JOINT_NAMES,
                        _si4(sp.q_des, f"{TOPIC_DESIRED}.position"), _si4(sp.qd_des, f"{TOPIC_DESIRED}.velocity"))


def decode_desired(fields: Mapping[str, Any]) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(tick, q_des, qd_des) from /scara/desired_joint_states fields."""
    return _stamped_floats(fields, TOPIC_DESIRED, "position", "velocity")  # type: ignore[return-value]


# --------------------------------------------------------------------------- axis controller


def encode_speed_command(cmd: SpeedCommand) -> WireMsg:
    """/scara/speed_command: ``position[i]`` D/A code (integer), ``velocity[i]`` volts,
    ``effort[i]`` the drive enable (1.0 enabled, 0.0 once the axis controller tripped; docs/faults.md)."""
    codes = _ints_to_floats(cmd.da_code, f"{TOPIC_SPEED_COMMAND}.position")
    if len(codes) != 4:
        raise ValueError(f"{TOPIC_SPEED_COMMAND}: expected 4 codes, got {len(codes)}")
    enable = 1.0 if cmd.enabled else 0.0
    return _joint_state(TOPIC_SPEED_COMMAND, cmd.tick, JOINT_NAMES, codes,
                        _si4(cmd.volts, f"{TOPIC_SPEED_COMMAND}.velocity"), [enable] * 4)


def decode_speed_command(fields: Mapping[str, Any]) -> SpeedCommand:
    """SpeedCommand from /scara/speed_command fields (codes checked integral).

    ``enabled``: every ``effort[i]`` is 1.0 (each must be 0.0 or 1.0); an empty ``effort``
    (bags from before the enable flag) means enabled.
    """
    _check_names(fields, TOPIC_SPEED_COMMAND)
    tick = _tick_of_header(fields, TOPIC_SPEED_COMMAND)
    codes = _ints_from(_get(fields, "position"), f"{TOPIC_SPEED_COMMAND}.position", 4)
    volts = tuple(_floats(_get(fields, "velocity"), f"{TOPIC_SPEED_COMMAND}.velocity", 4))
    effort = _get(fields, "effort")
    enabled = True
    if len(effort):
        flags = _floats(effort, f"{TOPIC_SPEED_COMMAND}.effort", 4)
        if any(e not in (0.0, 1.0) for e in flags):
            raise ValueError(f"{TOPIC_SPEED_COMMAND}.effort: drive enable flags must be 0.0 or 1.0, got {flags}")
        enabled = all(e == 1.0 for e in flags)
    return SpeedCommand(tick, codes, volts, enabled)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- servo driver


def encode_pwm(s: PwmSchedule) -> WireMsg:
    """/scara/pwm: one JointTrajectory point per fine time interval.

    ``points[j].positions`` = bridge states (+1, 0, -1) of the four motors,
    ``time_from_start`` = start offset (integer ns, sec/nanosec), ``points[0].effort`` =
    commanded duty per motor; ``effort`` of the other points and all velocities /
    accelerations are empty.
    """
    tick = _tick(s.tick)
    _check_schedule(s.starts_ns, s.states, TOPIC_PWM)
    duty = _floats(s.duty, f"{TOPIC_PWM}.points[0].effort", 4)
    points = []
    rowf = _ROW_FLOATS
    for start, states in zip(s.starts_ns, s.states, strict=True):
        fl = rowf.get(id(states)) if _is_canonical(states) else None
        points.append({
            "positions": list(fl) if fl is not None else [float(int(b)) for b in states],
            "velocities": [],
            "accelerations": [],
            "effort": [],
            "time_from_start": {"sec": 0, "nanosec": start} if start.__class__ is int and 0 <= start < NS_PER_S
            else stamp_fields(int(start)),
        })
    points[0]["effort"] = duty
    fields = {"header": _header(tick), "joint_names": list(JOINT_NAMES), "points": points}
    return WireMsg(TOPIC_PWM, JOINT_TRAJECTORY, tick * TICK_NS, fields)


def _check_schedule(starts: Sequence[int], states: Sequence[Sequence[int]], topic: str) -> None:
    if not 1 <= len(starts) <= MAX_FTI:
        raise ValueError(f"{topic}: 1..{MAX_FTI} fine time intervals expected, got {len(starts)}")
    if len(states) != len(starts):
        raise ValueError(f"{topic}: {len(starts)} interval starts but {len(states)} state rows")
    if starts[0] != 0:
        raise ValueError(f"{topic}: points[0].time_from_start must be 0, got {starts[0]} ns")
    prev = 0
    for t in starts[1:]:   # fast path: the same checks without building messages
        if not prev < t < TICK_NS:
            break
        prev = t
    else:
        if all(_is_canonical(row) for row in states):  # canonical rows are valid by construction
            return
    for j in range(1, len(starts)):
        if not starts[j - 1] < starts[j] < TICK_NS:
            raise ValueError(f"{topic}: points[{j}].time_from_start {starts[j]} ns must increase and stay "
                             f"below {TICK_NS} ns")
    for j, row in enumerate(states):
        if len(row) != 4:
            raise ValueError(f"{topic}: points[{j}].positions: expected 4 bridge states, got {len(row)}")
        for i, b in enumerate(row):
            if isinstance(b, bool) or b not in (-1, 0, 1):
                raise ValueError(f"{topic}: points[{j}].positions[{i}]: bridge state must be -1, 0 or +1, got {b!r}")


def decode_pwm(fields: Mapping[str, Any]) -> PwmSchedule:
    """PwmSchedule from /scara/pwm fields (states integral in {-1, 0, 1}, offsets on ns, sorted)."""
    tick = _tick_of_header(fields, TOPIC_PWM)
    names = list(_get(fields, "joint_names"))
    if names != list(JOINT_NAMES):
        raise ValueError(f"{TOPIC_PWM}: joint_names must be {list(JOINT_NAMES)}, got {names}")
    points = list(_get(fields, "points"))
    if not points:
        raise ValueError(f"{TOPIC_PWM}: no points")
    starts, states = [], []
    for j, p in enumerate(points):
        starts.append(stamp_ns_of(_get(p, "time_from_start"), f"{TOPIC_PWM}: points[{j}].time_from_start"))
        states.append(_ints_from(_get(p, "positions"), f"{TOPIC_PWM}: points[{j}].positions", 4))
    _check_schedule(starts, states, TOPIC_PWM)
    duty = tuple(_floats(_get(points[0], "effort"), f"{TOPIC_PWM}: points[0].effort", 4))
    for j, p in enumerate(points[1:], start=1):
        if len(_get(p, "effort")):
            raise ValueError(f"{TOPIC_PWM}: points[{j}].effort must be empty (duty travels on point 0)")
    return PwmSchedule(tick, tuple(starts), tuple(states), duty)  # type: ignore[arg-type]


def encode_current_command(tick: int, speed_rad_s: Iterable[float], i_cmd_A: Iterable[float]) -> WireMsg:
    """/scara/current_command: ``velocity`` measured motor speed (rad/s), ``effort`` I_d (A)."""
    return _joint_state(TOPIC_CURRENT_COMMAND, tick, JOINT_NAMES, (),
                        _si4(speed_rad_s, f"{TOPIC_CURRENT_COMMAND}.velocity"),
                        _si4(i_cmd_A, f"{TOPIC_CURRENT_COMMAND}.effort"))


def decode_current_command(fields: Mapping[str, Any]) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(tick, measured motor speed rad/s, current command A)."""
    return _stamped_floats(fields, TOPIC_CURRENT_COMMAND, "velocity", "effort")  # type: ignore[return-value]


# --------------------------------------------------------------------------- plant


def encode_sensors(rec: Sensors) -> WireMsg:
    """/scara/sensors: ``position`` encoder counts, ``effort`` current A/D codes (integers)."""
    counts = _ints_to_floats(rec.counts, f"{TOPIC_SENSORS}.position")
    codes = _ints_to_floats(rec.current_adc, f"{TOPIC_SENSORS}.effort")
    if len(counts) != 4 or len(codes) != 4:
        raise ValueError(f"{TOPIC_SENSORS}: expected 4 counts and 4 current codes")
    return _joint_state(TOPIC_SENSORS, rec.tick, JOINT_NAMES, counts, (), codes)


def decode_sensors(fields: Mapping[str, Any]) -> Sensors:
    """Sensors from /scara/sensors fields (integral counts/codes, stamp on the tick grid)."""
    _check_names(fields, TOPIC_SENSORS)
    tick = _tick_of_header(fields, TOPIC_SENSORS)
    counts = _ints_from(_get(fields, "position"), f"{TOPIC_SENSORS}.position", 4)
    codes = _ints_from(_get(fields, "effort"), f"{TOPIC_SENSORS}.effort", 4)
    return Sensors(tick, counts, codes)  # type: ignore[arg-type]


def encode_encoder(rec: Encoder) -> WireMsg:
    """/scara/encoder: ``position`` encoder counts (integers), every 1.6 ms."""
    counts = _ints_to_floats(rec.counts, f"{TOPIC_ENCODER}.position")
    if len(counts) != 4:
        raise ValueError(f"{TOPIC_ENCODER}: expected 4 counts")
    return _joint_state(TOPIC_ENCODER, rec.tick, JOINT_NAMES, counts)


def decode_encoder(fields: Mapping[str, Any]) -> Encoder:
    """Encoder from /scara/encoder fields (integral counts, stamp on the tick grid)."""
    _check_names(fields, TOPIC_ENCODER)
    tick = _tick_of_header(fields, TOPIC_ENCODER)
    return Encoder(tick, _ints_from(_get(fields, "position"), f"{TOPIC_ENCODER}.position", 4))  # type: ignore[arg-type]


def encode_clock(tick: int) -> WireMsg:
    """/clock: rosgraph_msgs/Clock of tick * 0.2 ms."""
    ns = _tick(tick) * TICK_NS
    return WireMsg(TOPIC_CLOCK, CLOCK, ns, {"clock": stamp_fields(ns)})


def decode_clock(fields: Mapping[str, Any]) -> int:
    """Tick of a /clock message (on the tick grid)."""
    return _tick_of_ns(stamp_ns_of(_get(fields, "clock"), f"{TOPIC_CLOCK}: clock"), TOPIC_CLOCK)


def encode_joint_states(tick: int, q: Iterable[float], qd: Iterable[float], tau: Iterable[float]) -> WireMsg:
    """/scara/joint_states: link side SI (rad, m; rad/s, m/s; N m, N)."""
    t = TOPIC_JOINT_STATES
    return _joint_state(t, tick, JOINT_NAMES, _si4(q, f"{t}.position"), _si4(qd, f"{t}.velocity"),
                        _si4(tau, f"{t}.effort"))


def encode_motor_states(tick: int, angle_rad: Iterable[float], speed_rad_s: Iterable[float],
                        torque_Nm: Iterable[float]) -> WireMsg:
    """/scara/motor_states: motor shaft angle (rad), speed (rad/s), torque K_t I_a (N m)."""
    t = TOPIC_MOTOR_STATES
    return _joint_state(t, tick, JOINT_NAMES, _si4(angle_rad, f"{t}.position"), _si4(speed_rad_s, f"{t}.velocity"),
                        _si4(torque_Nm, f"{t}.effort"))


def decode_joint_state_si(fields: Mapping[str, Any], topic: str = TOPIC_JOINT_STATES
                          ) -> tuple[int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(tick, position, velocity, effort) of /scara/joint_states or /scara/motor_states."""
    return _stamped_floats(fields, topic, "position", "velocity", "effort")  # type: ignore[return-value]


def encode_robot_description(urdf: str) -> WireMsg:
    """/robot_description: std_msgs/String with the URDF (log time 0)."""
    if not isinstance(urdf, str):
        raise ValueError(f"{TOPIC_ROBOT_DESCRIPTION}: URDF must be a str, got {type(urdf).__name__}")
    return WireMsg(TOPIC_ROBOT_DESCRIPTION, STRING, 0, {"data": urdf})


def decode_robot_description(fields: Mapping[str, Any]) -> str:
    """The URDF text."""
    return str(_get(fields, "data"))


# --------------------------------------------------------------------------- diagnostics


def _value_str(v: Any) -> str:
    """Deterministic text of a status value: floats by repr (shortest round trip)."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if hasattr(v, "__index__"):
        return str(int(v))
    if isinstance(v, float) or hasattr(v, "dtype"):
        try:
            return repr(float(v))
        except TypeError:
            pass
    if isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
        seq = v.tolist() if hasattr(v, "tolist") else v
        return "[" + ", ".join(_value_str(x) for x in seq) + "]"
    return str(v)


def status_from_mapping(name: str, values: Mapping[str, Any] | None, *, level: int = LEVEL_OK,
                        message: str = "", hardware_id: str = "scara") -> DiagStatus:
    """DiagStatus from a core's ``status()`` mapping.

    Keys keep their insertion order; values become strings (floats by ``repr``, ints
    exact, sequences as ``[a, b, ...]``). Keys ``level`` / ``message`` in the mapping,
    if present, set the status level and message instead of becoming values.
    """
    vals = dict(values or {})
    if "level" in vals:
        level = int(vals.pop("level"))
    if "message" in vals:
        message = str(vals.pop("message"))
    return DiagStatus(name, level, message, hardware_id, tuple((str(k), _value_str(v)) for k, v in vals.items()))


def encode_diagnostics(tick: int, statuses: Sequence[DiagStatus]) -> WireMsg:
    """/diagnostics: DiagnosticArray stamped at ``tick``, one DiagnosticStatus per node."""
    tick = _tick(tick)
    out = []
    for s in statuses:
        if not 0 <= int(s.level) <= 255:
            raise ValueError(f"{TOPIC_DIAGNOSTICS}: level must be a byte, got {s.level}")
        out.append({
            "level": int(s.level),
            "name": str(s.name),
            "message": str(s.message),
            "hardware_id": str(s.hardware_id),
            "values": [{"key": str(k), "value": str(v)} for k, v in s.values],
        })
    return WireMsg(TOPIC_DIAGNOSTICS, DIAGNOSTIC_ARRAY, tick * TICK_NS, {"header": _header(tick), "status": out})


def encode_node_diagnostics(tick: int, node: str, status: Mapping[str, Any] | None, *, level: int = LEVEL_OK,
                            message: str = "") -> WireMsg:
    """/diagnostics of one node: a DiagnosticArray with the single status built from a core's ``status()``."""
    return encode_diagnostics(tick, [status_from_mapping(node, status, level=level, message=message)])


def decode_diagnostics(fields: Mapping[str, Any]) -> tuple[int, tuple[DiagStatus, ...]]:
    """(tick, statuses) from /diagnostics fields."""
    tick = _tick_of_header(fields, TOPIC_DIAGNOSTICS)
    out = []
    for s in _get(fields, "status"):
        level = _get(s, "level")
        if isinstance(level, (bytes, bytearray)):
            level = level[0]
        out.append(DiagStatus(str(_get(s, "name")), int(level), str(_get(s, "message")), str(_get(s, "hardware_id")),
                              tuple((str(_get(kv, "key")), str(_get(kv, "value"))) for kv in _get(s, "values"))))
    return tick, tuple(out)


# --------------------------------------------------------------------------- by topic

#: value of a topic -> its message, for the values the blocks publish (scara_common.composition)
_ENCODERS: dict[str, Any] = {
    TOPIC_SENSORS: lambda k, v: encode_sensors(v),
    TOPIC_ENCODER: lambda k, v: encode_encoder(v),
    TOPIC_PWM: lambda k, v: encode_pwm(v),
    TOPIC_CURRENT_COMMAND: lambda k, v: encode_current_command(*v),
    TOPIC_SPEED_COMMAND: lambda k, v: encode_speed_command(v),
    TOPIC_SETPOINT: lambda k, v: encode_setpoint(v),
    TOPIC_PAYLOAD: lambda k, v: encode_payload(v),
    TOPIC_DESIRED: lambda k, v: encode_desired(v),
    TOPIC_JOINT_STATES: lambda k, v: encode_joint_states(k, v.q, v.qd, v.tau_link),
    TOPIC_MOTOR_STATES: lambda k, v: encode_motor_states(k, v.theta_m, v.omega_m, v.tau_m),
    TOPIC_CLOCK: lambda k, v: encode_clock(v),
    TOPIC_ROBOT_DESCRIPTION: lambda k, v: encode_robot_description(v),
    TOPIC_DIAGNOSTICS: lambda k, v: encode_node_diagnostics(v.tick, v.node, v.status),
}

#: message fields of an input topic -> the value a block takes (the inverse of :func:`encode`)
DECODERS: dict[str, Any] = {
    TOPIC_SENSORS: decode_sensors,
    TOPIC_ENCODER: decode_encoder,
    TOPIC_PWM: decode_pwm,
    TOPIC_SPEED_COMMAND: decode_speed_command,
    TOPIC_SETPOINT: decode_setpoint,
    TOPIC_PAYLOAD: decode_payload,
}


def encode(topic: str, stamp: int, value: Any) -> WireMsg:
    """The message of a block's output value on ``topic`` at tick ``stamp``
    (values as scara_common.composition passes them: records, a JointSample, a tick, a URDF, ...)."""
    return _ENCODERS[topic](stamp, value)
