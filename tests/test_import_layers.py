"""Imports run downward only, every dependency is declared, ROS stays in the ROS layer.

Walks every module under ``ros2_ws/src`` (AST: module-level imports, function-level ones and
``importlib.import_module("...")`` with a literal name) and each package's ``package.xml``:

- layers (:func:`layer`, :data:`MAY_IMPORT`): scara_common at the bottom; the cores scara_main,
  scara_axis, scara_servo, scara_plant and scara_record, none importing another; scara_engine;
  scara_design; the ROS layer scara_ros (common and record only: the cores' package.xml depend on
  it for their nodes, so anything more would be a package cycle), the node modules
  ``scara_*/node.py`` (their own core, scara_common, scara_record, scara_ros; the axis and plant
  nodes also scara_main's job loading) and scara_bringup at the top;
- no rclpy or ROS message package in a module outside the ROS layer;
- no import inside a function: workspace modules never, third-party or standard modules only the
  heavy optional libraries of :data:`LAZY_OK`;
- package.xml: an ``<exec_depend>`` for every workspace package imported and no other (but
  :data:`RUNTIME_DEPENDS`), a rosdep key (:data:`ROSDEP`) for every third-party import, or for a
  pip-only library (:data:`PIP_ONLY`, pinned in requirements.txt) its name in an XML comment; no
  key nothing imports (but :data:`DYNAMIC_DEPENDS`); no dependency cycle between the packages
  (colcon refuses one); each a valid ament_python package (format 3, setup.py, setup.cfg,
  resource marker).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"

CORES = ("scara_main", "scara_axis", "scara_servo", "scara_plant", "scara_record")
NODE_CORES = ("scara_main", "scara_axis", "scara_servo", "scara_plant")
#: ROS client library and message packages: only the ROS layer (scara_ros, the nodes, scara_bringup)
ROS_PACKAGES = ("rclpy", "std_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs", "diagnostic_msgs",
                "builtin_interfaces", "rcl_interfaces", "lifecycle_msgs", "std_srvs")
ROS_LAYERS = ("ros", "bringup")

#: layer -> the layers its modules may import (a node layer "node:<core>" is handled in may_import)
MAY_IMPORT: dict[str, tuple[str, ...]] = {
    "common": ("common",),
    **{f"core:{c}": ("common", f"core:{c}") for c in CORES},
    "engine": ("common", *(f"core:{c}" for c in CORES), "engine"),
    "design": ("common", *(f"core:{c}" for c in CORES), "engine", "design"),
    "ros": ("common", "core:scara_record", "ros"),
}
#: modules of scara_main a node of another core may use: the job file loading (from_job_file, JobError)
NODE_JOB_LOADING = {"scara_axis": ("scara_main.controller", "scara_main.job"),
                    "scara_plant": ("scara_main.controller", "scara_main.job")}

#: third-party (or standard) modules that may be imported inside a function, with the reason
LAZY_OK = {
    "matplotlib": "report, sweep, tune and sizing plots only: ~0.5 s of import that a run or a spec check never needs",
    "optuna": "scripts/tune only (optional, pip-only); its import costs ~1 s",
    "distributed": "only with --scheduler ADDRESS (sweeps and tuning on a Dask cluster); its import costs ~1 s",
    "dask": "only with --scheduler ADDRESS, as distributed",
}

#: third-party import -> rosdep key (ROS packages are their own key)
ROSDEP = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "ruamel": "python3-ruamel.yaml",
    **{p: p for p in ROS_PACKAGES},
}
#: third-party import -> its PyPI name: no rosdep key that resolves on ROS 2 Jazzy (Ubuntu 24.04);
#: the package.xml names it in a comment, requirements.txt pins it
PIP_ONLY = {"numba": "numba", "rosbags": "rosbags", "optuna": "optuna", "distributed": "distributed",
            "dask": "dask"}
#: declared workspace packages no module imports, with the reason
RUNTIME_DEPENDS = {
    "scara_bringup": {p: "the launcher starts its node as a process (python -m <package>.node)"
                      for p in ("scara_axis", "scara_servo", "scara_plant")},
}
#: declared ROS packages used without an import statement, with the reason
DYNAMIC_DEPENDS = {
    "scara_ros": {**{p: "scara_ros.rclpy_msgs.msg_class imports the message module by name (importlib)"
                     for p in ("std_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs", "diagnostic_msgs")},
                  "builtin_interfaces": "every header stamp is a builtin_interfaces/Time"},
}


# --------------------------------------------------------------------------- the walk


@dataclass(frozen=True)
class Imp:
    """One import of module ``src`` (file:line): ``target`` a dotted module, ``hidden`` inside a function."""

    src: str
    target: str
    line: int
    hidden: bool

    @property
    def where(self) -> str:
        return f"{module_path(self.src).relative_to(ROOT)}:{self.line}"


@cache
def packages() -> tuple[str, ...]:
    return tuple(sorted(p.name for p in SRC.iterdir() if (p / "package.xml").is_file()))


@cache
def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of every workspace package."""
    out = {}
    for pkg in packages():
        for f in sorted((SRC / pkg / pkg).rglob("*.py")):
            parts = f.relative_to(SRC / pkg).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def module_path(mod: str) -> Path:
    return modules()[mod]


def _resolve(src: str, node: ast.ImportFrom) -> str:
    """Absolute module of a (possibly relative) ``from X import ...``."""
    if not node.level:
        return node.module or ""
    is_pkg = module_path(src).name == "__init__.py"
    base = src.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _targets(src: str, node: ast.AST) -> list[str]:
    """The modules an import node loads (``from pkg import mod`` names the submodule when it is one)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        mod = _resolve(src, node)
        subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules()]
        return subs or [mod]
    # importlib.import_module("literal") / __import__("literal")
    return [node.args[0].value]  # type: ignore[attr-defined]


def _is_dynamic_import(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call) or not node.args or not isinstance(node.args[0], ast.Constant):
        return False
    if not isinstance(node.args[0].value, str):
        return False
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
    return name in ("import_module", "__import__")


@cache
def imports() -> tuple[Imp, ...]:
    out: list[Imp] = []
    for mod, path in modules().items():
        tree = ast.parse(path.read_text(), str(path))

        def walk(node: ast.AST, hidden: bool, mod: str = mod) -> None:
            for ch in ast.iter_child_nodes(node):
                if isinstance(ch, (ast.Import, ast.ImportFrom)) or _is_dynamic_import(ch):
                    out.extend(Imp(mod, t, ch.lineno, hidden) for t in _targets(mod, ch))  # type: ignore[attr-defined]
                walk(ch, hidden or isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

        walk(tree, False)
    return tuple(out)


def top(name: str) -> str:
    return name.split(".")[0]


def is_workspace(name: str) -> bool:
    return top(name) in packages()


def is_third_party(name: str) -> bool:
    return not is_workspace(name) and top(name) not in sys.stdlib_module_names and top(name) != "__future__"


def layer(mod: str) -> str:
    pkg = top(mod)
    if pkg in NODE_CORES and mod == f"{pkg}.node":
        return f"node:{pkg}"
    if pkg in CORES:
        return f"core:{pkg}"
    return {"scara_common": "common", "scara_engine": "engine", "scara_design": "design", "scara_ros": "ros",
            "scara_bringup": "bringup"}[pkg]


def may_import(src: str, target: str) -> bool:
    a, b = layer(src), layer(target)
    if a == "bringup":
        return True
    if a.startswith("node:"):
        core = a.split(":")[1]
        return (b in ("common", "core:scara_record", "ros", f"core:{core}")
                or target in NODE_JOB_LOADING.get(core, ()))
    return b in MAY_IMPORT[a]


def is_ros_layer(mod: str) -> bool:
    return layer(mod) in ROS_LAYERS or layer(mod).startswith("node:")


def _fail(rule: str, bad: list[str]) -> None:
    if bad:
        pytest.fail(f"{rule}:\n  " + "\n  ".join(sorted(set(bad))), pytrace=False)


# --------------------------------------------------------------------------- package.xml


@cache
def package_xml(pkg: str) -> tuple[ET.Element, str]:
    path = SRC / pkg / "package.xml"
    return ET.parse(path).getroot(), path.read_text()


def exec_depends(pkg: str) -> list[str]:
    root, _ = package_xml(pkg)
    return [e.text.strip() for e in root.findall("exec_depend") if e.text]


def xml_comments(pkg: str) -> str:
    return " ".join(re.findall(r"<!--(.*?)-->", package_xml(pkg)[1], re.S))


def imported_by_package(pkg: str) -> set[str]:
    return {i.target for i in imports() if top(i.src) == pkg}


# --------------------------------------------------------------------------- the rules


def test_the_walk_sees_every_package_and_their_imports() -> None:
    assert set(packages()) == {"scara_common", *CORES, "scara_engine", "scara_design", "scara_ros", "scara_bringup"}
    assert all(layer(m) for m in modules())
    targets = {(i.src, i.target) for i in imports()}
    assert ("scara_engine.graph", "scara_main.controller") in targets      # from X import Y
    assert ("scara_engine.compiled", "scara_record.cdr") in targets        # from package import submodule
    assert ("scara_engine.graph", "scara_common.graph") in targets


def test_no_upward_import() -> None:
    _fail("upward imports (layers: see this test's docstring)",
          [f"{i.where}: {i.src} [{layer(i.src)}] imports {i.target} [{layer(i.target)}]"
           for i in imports() if is_workspace(i.target) and not may_import(i.src, i.target)])


def test_ros_free_modules_do_not_import_ros() -> None:
    _fail("rclpy or a ROS message package imported outside scara_ros, the nodes and scara_bringup",
          [f"{i.where}: {i.src} imports {i.target}" for i in imports()
           if top(i.target) in ROS_PACKAGES and not is_ros_layer(i.src)])


def test_no_import_inside_a_function() -> None:
    _fail("imports inside a function (move them to the module top; only LAZY_OK libraries may wait)",
          [f"{i.where}: {i.src} imports {i.target} inside a function" for i in imports()
           if i.hidden and (is_workspace(i.target) or top(i.target) not in LAZY_OK)])


def test_lazy_libraries_are_only_imported_lazily_where_the_reason_holds() -> None:
    for name, reason in LAZY_OK.items():
        assert reason and name in PIP_ONLY | ROSDEP, name
    _fail("a LAZY_OK library imported at a module top (then it is not lazy: drop it from LAZY_OK or import it late)",
          [f"{i.where}: {i.src} imports {i.target}" for i in imports() if not i.hidden and top(i.target) in LAZY_OK])


def test_every_workspace_import_is_declared_and_every_declared_package_imported() -> None:
    bad = []
    for pkg in packages():
        deps = set(exec_depends(pkg))
        used = {top(t) for t in imported_by_package(pkg) if is_workspace(t)} - {pkg}
        bad += [f"{pkg}/package.xml: no <exec_depend>{p}</exec_depend> (imported)" for p in sorted(used - deps)]
        declared = {d for d in deps if d in packages()} - used - set(RUNTIME_DEPENDS.get(pkg, {}))
        bad += [f"{pkg}/package.xml: <exec_depend>{p}</exec_depend> but nothing imports it" for p in sorted(declared)]
    _fail("package.xml workspace dependencies", bad)


def test_every_third_party_import_has_a_rosdep_key_or_a_pip_note() -> None:
    requirements = (ROOT / "requirements.txt").read_text()
    bad = []
    for pkg in packages():
        deps = set(exec_depends(pkg))
        for name in sorted({top(t) for t in imported_by_package(pkg) if is_third_party(t)}):
            if name in ROSDEP:
                if ROSDEP[name] not in deps:
                    bad.append(f"{pkg}/package.xml: no <exec_depend>{ROSDEP[name]}</exec_depend> (imports {name})")
            elif name in PIP_ONLY:
                if not re.search(rf"\b{re.escape(PIP_ONLY[name])}\b", xml_comments(pkg)):
                    bad.append(f"{pkg}/package.xml: no comment naming the pip-only {PIP_ONLY[name]} (imports {name})")
                if not re.search(rf"^{re.escape(PIP_ONLY[name])}==", requirements, re.M):
                    bad.append(f"requirements.txt: {PIP_ONLY[name]} is not pinned ({pkg} imports {name})")
            else:
                bad.append(f"{pkg}: imports {name}: add its rosdep key to ROSDEP or it to PIP_ONLY in this test")
        keys = {v: k for k, v in ROSDEP.items()}
        for d in sorted(deps - set(packages())):
            if d not in keys:
                bad.append(f"{pkg}/package.xml: <exec_depend>{d}</exec_depend> is not a key this test knows (ROSDEP)")
            elif keys[d] not in {top(t) for t in imported_by_package(pkg)} and d not in DYNAMIC_DEPENDS.get(pkg, {}):
                bad.append(f"{pkg}/package.xml: <exec_depend>{d}</exec_depend> but nothing imports {keys[d]}")
    _fail("package.xml third-party dependencies", bad)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_package_dependency_cycle() -> None:
    graph = {p: {d for d in exec_depends(p) if d in packages()} for p in packages()}
    found = _cycle(graph)
    assert found is None, "package.xml dependency cycle (colcon refuses it): " + " -> ".join(found)


@pytest.mark.parametrize("pkg", ["scara_common", *CORES, "scara_engine", "scara_design", "scara_ros",
                                 "scara_bringup"])
def test_valid_ament_python_package(pkg: str) -> None:
    root, _ = package_xml(pkg)
    d = SRC / pkg
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("export/build_type") == "ament_python"
    assert (d / "resource" / pkg).is_file()
    assert f'package_name = "{pkg}"' in (d / "setup.py").read_text()
    assert f"$base/lib/{pkg}" in (d / "setup.cfg").read_text()
    assert (d / pkg / "__init__.py").is_file()


# --------------------------------------------------------------------------- checked by importing


_BLOCK_ROS = """
import importlib.abc, sys
ROS = {ros!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ROS:
            raise ImportError(f"ROS imported: {{name}}")
        return None
sys.meta_path.insert(0, Block())
import importlib
for m in {mods!r}:
    importlib.import_module(m)
print("ok", len({mods!r}))
"""


def test_ros_free_modules_import_without_ros() -> None:
    """Every module outside the ROS layer imports with rclpy and the message packages unavailable."""
    mods = sorted(m for m in modules() if not is_ros_layer(m))
    assert "scara_design.bench" in mods and "scara_record.bag" in mods
    code = _BLOCK_ROS.format(ros=ROS_PACKAGES, mods=mods)
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["ok", str(len(mods))]
