"""Job programs: the YAML file of taught points and programmed motions (Section III.1). ROS-free.

A job file (format: docs/jobs.md) holds the *teach mode* data (named points) and the
*program mode* data (a list of PTP / LIN / CIRC motions). :func:`load_job` validates all of it
against a robot (:class:`~scara_common.params.RobotParams`) and returns a frozen :class:`Job`
in SI units. Every problem raises :class:`JobError` naming the file, the line (from PyYAML's
composed node marks), the field (``motions[2].speed``) and the reason.

Units in the file: joints ``[A deg, B deg, Z mm, W deg]``; Cartesian ``xyz: [x mm, y mm, z mm,
phi deg]`` with tool z = -d2 - d3 (Eq. 1) and phi = theta1 + theta2 + theta4; ``speed``/``accel``
in % of the robot's maxima; ``payload`` kg; ``dwell``/``settle`` s.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scara_common.kinematics import (
    KinematicsError,
    check_joint_limits,
    forward_kinematics,
    inverse_kinematics,
)
from scara_common.params import ParameterError, RobotParams, load_robot

__all__ = [
    "JobError",
    "Point",
    "Motion",
    "Job",
    "ELBOWS",
    "MOTION_TYPES",
    "DEFAULT_SETTLE_S",
    "MAX_TIME_S",
    "load_job",
    "load_job_params",
    "make_point",
    "point_spec_from_values",
]

DEG = math.pi / 180.0
MM = 1e-3
ELBOWS = {"right": +1, "left": -1}   # right: theta2 >= 0 (elbow +1), left: theta2 <= 0
MOTION_TYPES = ("ptp", "lin", "circ")
DEFAULT_SETTLE_S = 0.3
# Longest dwell, settle or single motion (s): ten minutes of simulated time (3 M ticks). Longer is
# a typo (e.g. speed: 1e-7), and the planner checks every motion on its 1.6 ms grid.
MAX_TIME_S = 600.0
ELBOW_TOL_RAD = 1e-9   # |theta2| below this: arm stretched/folded, either elbow
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")

_TOP_KEYS = {"job", "robot", "points", "start", "motions", "settle"}
_TOP_REQUIRED = ("job", "points", "start", "motions")
_MOTION_KEYS = {"type", "to", "via", "speed", "accel", "payload", "dwell"}


class JobError(ValueError):
    """An invalid job file or motion. ``str()`` is ``FILE:LINE: FIELD: REASON``."""

    def __init__(self, path: str | Path, line: int | None, field: str, reason: str) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        self.reason = reason
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {field}: {reason}")


@dataclass(frozen=True)
class Point:
    """A taught point. ``q``: joint vector (rad, rad, m, rad); ``pose``: its tool pose (m, rad).

    ``elbow``: +1 (right, theta2 > 0), -1 (left, theta2 < 0) or 0 (theta2 = 0, either).
    ``taught``: "joints" or "xyz" (how the operator gave it).
    """

    name: str
    q: tuple[float, float, float, float]
    pose: tuple[float, float, float, float]
    elbow: int
    taught: str
    line: int | None = None


@dataclass(frozen=True)
class Motion:
    """One programmed motion. ``index`` counts from 0 in file order."""

    index: int
    type: str
    to: str
    via: str | None
    speed_pct: float
    accel_pct: float
    payload_kg: float
    dwell_s: float
    line: int | None = None

    @property
    def label(self) -> str:
        """``motions[i] (type to NAME)`` for messages."""
        via = f" via {self.via}" if self.via else ""
        return f"motions[{self.index}] ({self.type}{via} to {self.to})"


@dataclass(frozen=True)
class Job:
    """A validated job in SI. ``points`` keeps file order; ``params`` is the robot it was checked on."""

    name: str
    path: str
    robot: str | None
    points: Mapping[str, Point]
    start: str
    motions: tuple[Motion, ...]
    settle_s: float
    params: RobotParams = field(compare=False, repr=False)

    def error(self, motion: Motion | None, field_: str, reason: str) -> JobError:
        """A :class:`JobError` located at ``motion`` (its line) for planner-time failures."""
        return JobError(self.path, motion.line if motion else None, field_, reason)


# --------------------------------------------------------------------------- YAML with line numbers


# libyaml's parser where PyYAML has it (the same nodes and marks, ~10x faster); scalars are still
# resolved by the Python SafeLoader (_Tree._scalar)
_COMPOSER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Tree:
    """Plain Python data from a composed YAML node plus the line (1-based) of every path."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines: dict[tuple, int] = {}
        try:
            node = yaml.compose(text, Loader=_COMPOSER)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            line = mark.line + 1 if mark is not None else None
            raise JobError(path, line, "<yaml>", f"not valid YAML: {getattr(exc, 'problem', None) or exc}") from None
        if node is None:
            raise JobError(path, 1, "<file>", "empty file")
        self._loader = yaml.SafeLoader("")
        self.data = self._build(node, ())

    def _build(self, node: yaml.Node, where: tuple) -> Any:
        self.lines.setdefault(where, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for knode, vnode in node.value:
                key = self._scalar(knode, where)
                if key in out:
                    raise JobError(self.path, knode.start_mark.line + 1, _field(where + (key,)), "duplicate key")
                self.lines[where + (key,)] = knode.start_mark.line + 1
                out[key] = self._build(vnode, where + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self._build(v, where + (i,)) for i, v in enumerate(node.value)]
        return self._scalar(node, where)

    def _scalar(self, node: yaml.Node, where: tuple) -> Any:
        if not isinstance(node, yaml.ScalarNode):
            raise JobError(self.path, node.start_mark.line + 1, _field(where), "keys must be plain scalars")
        try:
            return self._loader.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            raise JobError(self.path, node.start_mark.line + 1, _field(where), f"bad value: {exc}") from None

    @classmethod
    def empty(cls, path: Path) -> _Tree:
        """A tree without data (errors then carry no line), for checking one point."""
        tree = cls.__new__(cls)
        tree.path, tree.lines, tree.data = path, {}, None
        return tree

    def line(self, where: tuple) -> int | None:
        while where and where not in self.lines:
            where = where[:-1]
        return self.lines.get(where)

    def err(self, where: tuple, reason: str) -> JobError:
        return JobError(self.path, self.line(where), _field(where), reason)


def _field(where: tuple) -> str:
    out = ""
    for k in where:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "<top>"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(tree: _Tree, where: tuple, v: Any) -> float:
    if not _is_number(v):
        raise tree.err(where, f"must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise tree.err(where, f"must be finite, got {v!r}")
    return float(v)


def _vector4(tree: _Tree, where: tuple, v: Any, what: str) -> list[float]:
    if not isinstance(v, list) or len(v) != 4:
        raise tree.err(where, f"must be a list of 4 numbers {what}, got {v!r}")
    return [_number(tree, where + (i,), x) for i, x in enumerate(v)]


def _name(tree: _Tree, where: tuple, v: Any, what: str) -> str:
    if not isinstance(v, str) or not _NAME_RE.match(v):
        raise tree.err(where, f"{what} must be a name (letters, digits, _ . -; not starting with a digit), got {v!r}")
    return v


# --------------------------------------------------------------------------- points


def point_spec_from_values(
    joints: list[float] | None = None, xyz: list[float] | None = None, elbow: str | None = None
) -> dict[str, Any]:
    """The YAML mapping of a point (what teach mode writes)."""
    if (joints is None) == (xyz is None):
        raise ValueError("give exactly one of joints or xyz")
    if joints is not None:
        if elbow is not None:
            raise ValueError("elbow only applies to an xyz point (a joint point fixes it)")
        return {"joints": [float(x) for x in joints]}
    return {"xyz": [float(x) for x in xyz], "elbow": elbow or "right"}


def make_point(params: RobotParams, name: str, spec: Any, tree: _Tree | None = None,
               where: tuple = ()) -> Point:
    """Validate one point mapping ``{joints: [...]}`` or ``{xyz: [...], elbow: ...}``.

    Raises :class:`JobError` (limits, reachability via :class:`KinematicsError`, format).
    """
    if tree is None:
        tree = _Tree.empty(Path("<point>"))
    if not isinstance(spec, dict):
        raise tree.err(where, f"point must be a mapping {{joints: [...]}} or {{xyz: [...], elbow: ...}}, got {spec!r}")
    for k in spec:
        if k not in ("joints", "xyz", "elbow"):
            raise tree.err(where + (k,), "unknown key (expected joints, or xyz and elbow)")
    has_j, has_x = "joints" in spec, "xyz" in spec
    if has_j == has_x:
        raise tree.err(
            where, "give exactly one of joints: [A deg, B deg, Z mm, W deg] or xyz: [x mm, y mm, z mm, phi deg]"
        )
    if has_j:
        if "elbow" in spec:
            raise tree.err(where + ("elbow",), "elbow only applies to an xyz point (joints fix the elbow)")
        a, b, z, w = _vector4(tree, where + ("joints",), spec["joints"], "[A deg, B deg, Z mm, W deg]")
        q = np.array([a * DEG, b * DEG, z * MM, w * DEG])
        try:
            check_joint_limits(params, q, what=f"point {name}")
        except KinematicsError as exc:
            raise tree.err(where + ("joints",), str(exc)) from None
        taught = "joints"
    else:
        x, y, z, phi = _vector4(tree, where + ("xyz",), spec["xyz"], "[x mm, y mm, z mm, phi deg]")
        elbow_name = spec.get("elbow", "right")
        if not isinstance(elbow_name, str) or elbow_name not in ELBOWS:
            raise tree.err(where + ("elbow",), f"must be 'right' or 'left', got {elbow_name!r}")
        try:
            q = inverse_kinematics(params, x * MM, y * MM, z * MM, phi * DEG, elbow=ELBOWS[elbow_name])
        except KinematicsError as exc:
            raise tree.err(where + ("xyz",), f"point {name}: {exc}") from None
        taught = "xyz"
    t2 = float(q[1])
    elbow = 0 if abs(t2) < ELBOW_TOL_RAD else (1 if t2 > 0 else -1)
    qt = tuple(float(v) for v in q)
    return Point(name, qt, tuple(forward_kinematics(params, q)), elbow, taught, tree.line(where))  # type: ignore[arg-type]


# --------------------------------------------------------------------------- job


def _robot_path(job_path: Path, robot: Any) -> Path | None:
    return None if robot is None else (job_path.parent / str(robot)).resolve()


def _read(path: Path) -> _Tree:
    try:
        text = path.read_text()
    except OSError as exc:
        raise JobError(path, None, "<file>", f"cannot read: {exc.strerror or exc}") from None
    return _Tree(path, text)


def load_job_params(path: str | Path) -> RobotParams:
    """The robot of a job file: its ``robot:`` file (relative to the job) or the paper's SCARA."""
    path = Path(path)
    tree = _read(path)
    robot = tree.data.get("robot") if isinstance(tree.data, dict) else None
    if robot is not None and not isinstance(robot, str):
        raise tree.err(("robot",), f"must be a path to a robot file or null, got {robot!r}")
    try:
        return load_robot(_robot_path(path, robot))
    except ParameterError as exc:
        raise tree.err(("robot",), f"robot file is invalid: {exc}") from None


def load_job(path: str | Path, params: RobotParams | None = None) -> Job:
    """Load and validate a job file against ``params`` (default: the job's own robot file).

    Raises :class:`JobError` naming file, line, field and reason.
    """
    path = Path(path)
    tree = _read(path)
    d = tree.data
    if not isinstance(d, dict):
        raise tree.err((), f"a job file must be a mapping, got {type(d).__name__}")
    for k in d:
        if k not in _TOP_KEYS:
            raise tree.err((k,), f"unknown key (expected one of {sorted(_TOP_KEYS)})")
    for k in _TOP_REQUIRED:
        if k not in d:
            raise JobError(path, 1, k, "missing")

    name = d["job"]
    if not isinstance(name, str) or not name.strip():
        raise tree.err(("job",), f"must be a non-empty name, got {name!r}")
    robot = d.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise tree.err(("robot",), f"must be a path to a robot file or null, got {robot!r}")
    if params is None:
        params = load_job_params(path)

    raw_points = d["points"]
    if not isinstance(raw_points, dict) or not raw_points:
        raise tree.err(("points",), "must be a non-empty mapping NAME: {joints: [...]} or {xyz: [...]}")
    points: dict[str, Point] = {}
    for pname, spec in raw_points.items():
        _name(tree, ("points", pname), pname, "point name")
        points[pname] = make_point(params, pname, spec, tree, ("points", pname))

    start = _name(tree, ("start",), d["start"], "start")
    if start not in points:
        raise tree.err(("start",), f"unknown point {start!r} (taught: {', '.join(points)})")

    raw_motions = d["motions"]
    if raw_motions is None:
        raw_motions = []
    if not isinstance(raw_motions, list):
        raise tree.err(("motions",), f"must be a list of motions, got {type(raw_motions).__name__}")
    motions = []
    payload = 0.0
    for i, m in enumerate(raw_motions):
        motion = _motion(tree, params, points, i, m, payload)
        payload = motion.payload_kg
        motions.append(motion)

    settle = DEFAULT_SETTLE_S
    if d.get("settle") is not None:
        settle = _number(tree, ("settle",), d["settle"])
        if not 0.0 <= settle <= MAX_TIME_S:
            raise tree.err(("settle",), f"must be >= 0 s and <= {MAX_TIME_S:g} s, got {settle}")
    return Job(
        name=name,
        path=str(path),
        robot=str(_robot_path(path, robot)) if robot is not None else None,
        points=points,
        start=start,
        motions=tuple(motions),
        settle_s=settle,
        params=params,
    )


def _motion(tree: _Tree, params: RobotParams, points: Mapping[str, Point], i: int, m: Any,
            prev_payload: float) -> Motion:
    where = ("motions", i)
    if not isinstance(m, dict):
        raise tree.err(where, f"a motion must be a mapping {{type: ..., to: ..., speed: ...}}, got {m!r}")
    for k in m:
        if k not in _MOTION_KEYS:
            raise tree.err(where + (k,), f"unknown key (expected one of {sorted(_MOTION_KEYS)})")
    for k in ("type", "to", "speed"):
        if k not in m:
            raise tree.err(where + (k,), "missing")
    mtype = m["type"]
    if mtype not in MOTION_TYPES:
        raise tree.err(where + ("type",), f"must be one of {', '.join(MOTION_TYPES)}, got {mtype!r}")

    def point_ref(key: str) -> str:
        ref = _name(tree, where + (key,), m[key], key)
        if ref not in points:
            raise tree.err(where + (key,), f"unknown point {ref!r} (taught: {', '.join(points)})")
        return ref

    to = point_ref("to")
    via = None
    if mtype == "circ":
        if "via" not in m:
            raise tree.err(where + ("via",), "missing (a circ motion needs a via point)")
        via = point_ref("via")
    elif "via" in m:
        raise tree.err(where + ("via",), f"only a circ motion has a via point, not {mtype}")

    def pct(key: str, default: float | None) -> float:
        if key not in m and default is not None:
            return default
        v = _number(tree, where + (key,), m[key])
        if not 0.0 < v <= 100.0:
            raise tree.err(where + (key,), f"must be in (0, 100] % of the maximum, got {v}")
        return v

    speed = pct("speed", None)
    accel = pct("accel", 100.0)
    payload = prev_payload
    if "payload" in m:
        payload = _number(tree, where + ("payload",), m["payload"])
        if not 0.0 <= payload <= params.max_payload_kg:
            raise tree.err(where + ("payload",), f"must be in [0, {params.max_payload_kg:g}] kg, got {payload}")
    dwell = 0.0
    if "dwell" in m:
        dwell = _number(tree, where + ("dwell",), m["dwell"])
        if not 0.0 <= dwell <= MAX_TIME_S:
            raise tree.err(where + ("dwell",), f"must be >= 0 s and <= {MAX_TIME_S:g} s, got {dwell}")
    return Motion(i, mtype, to, via, speed, accel, payload, dwell, tree.line(where))
