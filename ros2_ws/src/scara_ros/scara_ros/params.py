"""Node parameter declaration and validation (``--ros-args -p`` / ``--params-file``).

Every parameter is declared with a typed default (rclpy refuses an override of another
type) and checked by a small predicate; a refused value raises
:class:`NodeParameterError`, which ``run_node`` turns into a clear message and exit 2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from scara_common.params import ParameterError, RobotParams, load_robot

__all__ = ["NodeParameterError", "Param", "declare_params", "load_robot_param", "existing_file", "one_of"]


class NodeParameterError(ValueError):
    """A node parameter is missing or invalid; ``str()`` names node, parameter and reason."""

    def __init__(self, node: str, name: str, reason: str) -> None:
        self.node, self.name, self.reason = node, name, reason
        super().__init__(f"node '{node}': parameter '{name}': {reason}")


Check = Callable[[Any], "str | None"]   # returns the reason the value is refused, or None


@dataclass(frozen=True)
class Param:
    """One node parameter: name, typed default (or a ``Parameter.Type`` when it has none)."""

    name: str
    default: Any
    description: str
    check: Check | None = None
    required: bool = False


def existing_file(v: str) -> str | None:
    """Refuse a path that is not a readable file (empty means 'use the default')."""
    if v and not Path(v).is_file():
        return f"no such file: {v!r}"
    return None


def one_of(*choices: str) -> Check:
    def check(v: str) -> str | None:
        return None if v in choices else f"must be one of {list(choices)}, got {v!r}"

    return check


def declare_params(node: Node, specs: list[Param]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, validate, and return ``{name: value}``.

    Unset parameters declared with a ``Parameter.Type`` come back as ``None``.
    """
    out: dict[str, Any] = {}
    name = node.get_name()
    for p in specs:
        desc = ParameterDescriptor(description=p.description)
        try:
            value = node.declare_parameter(p.name, p.default, desc).value
        except InvalidParameterTypeException as exc:
            want = p.default.name if isinstance(p.default, Parameter.Type) else type(p.default).__name__
            raise NodeParameterError(name, p.name, f"must be of type {want} ({exc})") from None
        except ParameterUninitializedException:
            value = None
        if value is None or (p.required and value == ""):
            if p.required:
                raise NodeParameterError(name, p.name, "is required (pass --ros-args -p NAME:=VALUE)")
            out[p.name] = None
            continue
        if p.check is not None:
            reason = p.check(value)
            if reason:
                raise NodeParameterError(name, p.name, reason)
        out[p.name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value
    _refuse_unknown(node, specs)
    return out


def _refuse_unknown(node: Node, specs: list[Param]) -> None:
    """Refuse a ``-p`` / params-file value for a parameter this node does not declare.

    rclpy silently ignores undeclared overrides, so a misspelt name (``payload_kgg:=5``) would
    run with the default. The overrides of this node are rclpy's ``Node._parameter_overrides``
    (no public accessor); ``qos_overrides.*`` are declared later by rclpy itself and pass.
    A params file's ``/**`` section therefore may only hold parameters every node takes
    (robot_file, record, start_timeout_s); put the others under the node's name.
    """
    overrides = getattr(node, "_parameter_overrides", None) or {}
    unknown = sorted(n for n in overrides if not n.startswith("qos_overrides.") and not node.has_parameter(n))
    if unknown:
        takes = ", ".join(p.name for p in specs)
        raise NodeParameterError(node.get_name(), unknown[0], f"unknown parameter (this node takes: {takes})")


ROBOT_FILE = Param("robot_file", "", "robot parameter file (default: scara_common/config/scara.yaml)", existing_file)


def load_robot_param(node: Node, path: str) -> RobotParams:
    """Load the robot file named by the ``robot_file`` parameter; refuse it clearly."""
    try:
        return load_robot(path or None)
    except ParameterError as exc:
        raise NodeParameterError(node.get_name(), "robot_file", str(exc)) from None
