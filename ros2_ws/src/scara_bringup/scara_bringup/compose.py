"""Block nodes in one process (composition): ``python -m scara_bringup.compose servo plant --ros-args ...``.

Each block is still its own ROS 2 node (its name, parameters, /diagnostics, topics); between the
co-located ones values are handed over in-process (the compiled runner of
scara_bringup.compiled_host, or with ``--python-host`` scara_ros.host.Host, the in-process engine's
runner), everything is still published for observers and the recorder. Parameters per node come
from a params file with one section per node name (``/scara_servo: ros__parameters: ...``), or
``/**`` for what every node takes; ``-p`` applies to every node of the process.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from scara_axis.node import AxisNode
from scara_main.node import MainNode
from scara_plant.node import PlantNode
from scara_ros.host import run_nodes
from scara_servo.node import ServoNode

from scara_bringup.compiled_host import CompiledHost

__all__ = ["NODE_CLASSES", "BLOCK_NAMES", "parse_group", "main"]

#: block name -> its node class
NODE_CLASSES = {"main": MainNode, "axis": AxisNode, "servo": ServoNode, "plant": PlantNode}
BLOCK_NAMES = tuple(NODE_CLASSES)


def parse_group(text: str) -> tuple[str, ...]:
    """``"servo+plant"``, ``"servo,plant"`` or ``"all"`` -> the block names in graph order; ValueError
    naming what is wrong."""
    if text.strip() == "all":
        return BLOCK_NAMES
    names = [n.strip() for n in text.replace("+", ",").split(",") if n.strip()]
    bad = [n for n in names if n not in NODE_CLASSES]
    if bad or not names:
        raise ValueError(f"unknown node {bad[0] if bad else text!r} (nodes: {', '.join(BLOCK_NAMES)}, or all)")
    if len(set(names)) != len(names):
        raise ValueError(f"a node named twice in {text!r}")
    return tuple(n for n in BLOCK_NAMES if n in names)


def main(argv: Sequence[str] | None = None) -> int:
    """``compose [--python-host] NODE... [--ros-args ...]``: the nodes on the compiled runner
    (scara_bringup.compiled_host), or with ``--python-host`` on the Python faces of the blocks."""
    args = list(sys.argv[1:] if argv is None else argv)
    ros = args.index("--ros-args") if "--ros-args" in args else len(args)
    names = [a for a in args[:ros] if a != "--python-host"]
    try:
        group = parse_group(",".join(names))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    host = None if "--python-host" in args[:ros] else CompiledHost
    return run_nodes([NODE_CLASSES[n] for n in group], [sys.argv[0], *args[ros:]], host_class=host)


def exit_now(code: int) -> None:
    """Exit once :func:`scara_ros.host.run_nodes` has torn everything down, without the interpreter's
    finalization: its last garbage collection (numba's dispatchers, rclpy's objects) took 0.6-1.8 s
    here after a SIGINT, over the launcher's grace under load (the process was then SIGKILLed and its
    CPU time lost to the bench); nothing is left to flush but the standard streams."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_now(main())
