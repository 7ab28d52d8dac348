"""Node guard of the test suite: record every rclpy node created while ``SCARA_NODE_GUARD`` is set.

``tests/conftest.py`` sets ``SCARA_NODE_GUARD`` (a directory) for each test without
``@pytest.mark.ros`` and puts this directory on ``PYTHONPATH``, so ``sitecustomize`` installs the
guard in every Python process the test starts (the nodes a launcher starts are grandchildren:
they inherit the environment too). Creating a node then writes ``<dir>/<pid>-<name>.txt`` (the
process's argv) and raises: the test fails although it started the node in another process.
The check is made at node creation, so a process that never creates a node costs nothing.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys
from pathlib import Path

ENV = "SCARA_NODE_GUARD"
DIR = Path(__file__).resolve().parent


def _patch(node_cls: type) -> None:
    real = node_cls.__init__

    def __init__(self, node_name, *args, **kwargs):  # noqa: ANN001 - rclpy's signature
        where = os.environ.get(ENV)
        if where:
            report = Path(where) / f"{os.getpid()}-{node_name}.txt"
            report.write_text(" ".join(sys.argv) + "\n")
            raise RuntimeError(f"node guard: node '{node_name}' started by a test not marked @pytest.mark.ros")
        real(self, node_name, *args, **kwargs)

    node_cls.__init__ = __init__


class _Finder(importlib.abc.MetaPathFinder):
    """Wraps the loader of ``rclpy.node`` so ``Node`` is patched as soon as it is defined."""

    def find_spec(self, name, path=None, target=None):  # noqa: ANN001, ANN201 - importlib protocol
        if name != "rclpy.node":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        exec_real = spec.loader.exec_module

        def exec_module(module):  # noqa: ANN001
            exec_real(module)
            _patch(module.Node)

        spec.loader.exec_module = exec_module
        return spec


def install() -> None:
    """Patch ``rclpy.node.Node`` now if it is imported, else when it is (idempotent)."""
    if any(isinstance(f, _Finder) for f in sys.meta_path) or getattr(sys.modules.get("rclpy.node"), "_guarded", 0):
        return
    mod = sys.modules.get("rclpy.node")
    if mod is not None:
        _patch(mod.Node)
        mod._guarded = 1
    else:
        sys.meta_path.insert(0, _Finder())
