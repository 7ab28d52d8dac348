"""Teach mode: add or replace a named point in a job file (Section III.1). ROS-free CLI.

    python -m scara_main.teach JOB.yaml NAME --joints A B Z W        # deg deg mm deg
    python -m scara_main.teach JOB.yaml NAME --xyz X Y Z PHI [--elbow left|right]   # mm mm mm deg

The point is checked against the job's robot (joint limits; reachability via the closed-form
IK, Eqs. 2-5) before the file is touched. The rest of the file is kept (keys, order, values);
the file is rewritten by PyYAML, so comments other than the leading comment block are lost.
A missing job file is created with the point as its start. Exit status 0 on success, 2 with a
message on stderr on any error.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from scara_common import inputfile
from scara_common.params import ParameterError, load_robot

from scara_main.job import (
    DEFAULT_SETTLE_S,
    JobError,
    Point,
    _name,
    _read,
    _robot_path,
    _Tree,
    load_job,
    make_point,
    point_spec_from_values,
)

__all__ = ["teach_point", "dump_job", "main"]


def _flow(value: Any) -> str:
    text = inputfile.dump(value, default_flow_style=True, width=1 << 30)
    return text.removesuffix("\n...\n").strip()  # a bare scalar ends with a document-end marker


def dump_job(data: dict[str, Any], header: str = "") -> str:
    """Job mapping -> YAML text: block style at the top, one flow-style line per point and motion."""
    out = [header] if header else []
    for key, value in data.items():
        if key == "points" and isinstance(value, dict) and value:
            out.append("points:")
            out.extend(f"  {_flow(name)}: {_flow(spec)}" for name, spec in value.items())
        elif key == "motions" and isinstance(value, list) and value:
            out.append("motions:")
            out.extend(f"  - {_flow(m)}" for m in value)
        else:
            out.append(f"{_flow(key)}: {_flow(value)}")
    return "\n".join(out) + "\n"


def teach_point(path: str | Path, name: str, *, joints: list[float] | None = None,
                xyz: list[float] | None = None, elbow: str | None = None) -> Point:
    """Add or replace point ``name`` of job file ``path`` after checking it; returns the checked point.

    Raises :class:`~scara_main.job.JobError` (or ``ValueError`` for bad arguments); the file is
    unchanged on error.
    """
    path = Path(path)
    header = ""
    if path.is_dir():
        raise JobError(path, None, "<file>", "is a directory, not a job file")
    if not path.parent.is_dir():
        raise JobError(path, None, "<file>", f"directory {path.parent} does not exist")
    if path.exists():
        tree = _read(path)
        data = tree.data
        if not isinstance(data, dict):
            raise JobError(path, 1, "<top>", f"a job file must be a mapping, got {type(data).__name__}")
        lines = inputfile.read_text(path).splitlines()
        lead = []
        for ln in lines:
            if not ln.startswith("#"):
                break
            lead.append(ln)
        header = "\n".join(lead)
    else:
        tree = _Tree.empty(path)
        data = {"job": path.stem, "robot": None, "points": {}, "start": name, "motions": [],
                "settle": DEFAULT_SETTLE_S}
    robot = data.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise tree.err(("robot",), f"must be a path to a robot file or null, got {robot!r}")
    try:
        params = load_robot(_robot_path(path, robot))
    except ParameterError as exc:
        raise tree.err(("robot",), f"robot file is invalid: {exc}") from None

    _name(_Tree.empty(path), ("points", name), name, "point name")
    spec = point_spec_from_values(joints=joints, xyz=xyz, elbow=elbow)
    point = make_point(params, name, spec, _Tree.empty(path), ("points", name))

    points = data.get("points")
    if points is None:
        points = {}
    if not isinstance(points, dict):
        raise tree.err(("points",), f"must be a mapping of named points, got {type(points).__name__}")
    points[name] = spec  # replacing keeps the point's place in the file
    data["points"] = points

    text = dump_job(data, header)
    if _Tree(path, text).data != data:   # pragma: no cover - dump_job quotes what would read differently
        raise JobError(path, None, "<file>", "the rewritten file would not read back the same; file unchanged")
    _write_if_it_loads(path, text)
    return point


def _write_if_it_loads(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` only if the result loads as a job (checked on a temporary file
    next to it, renamed over it); errors name ``path``, never the temporary file."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or Path("."))
    except OSError as exc:
        raise JobError(path, None, "<file>", f"cannot write in {path.parent}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        try:
            load_job(tmp)
        except JobError as exc:
            reason = exc.reason.replace(tmp, str(path))
            raise JobError(path, exc.line, exc.field, f"{reason} (the job would not load after teaching; "
                                                      "file unchanged)") from None
        os.replace(tmp, path)
    except OSError as exc:
        raise JobError(path, None, "<file>", f"cannot write: {exc.strerror or exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)


def _parser() -> argparse.ArgumentParser:
    ap = inputfile.ArgumentParser(
        prog="teach", description="Teach mode: add or replace a named point of a job file (checked first; the "
        "file is rewritten only if the result loads).", epilog=inputfile.exit_status_help())
    ap.add_argument("job", help="job YAML file (created if missing)")
    ap.add_argument("name", help="point name")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--joints", nargs=4, type=float, metavar=("A", "B", "Z", "W"), help="joints: deg deg mm deg")
    g.add_argument("--xyz", nargs=4, type=float, metavar=("X", "Y", "Z", "PHI"),
                   help="tool pose: x mm, y mm, z mm (= -d2 - d3), phi deg")
    ap.add_argument("--elbow", choices=("left", "right"), help="arm configuration for --xyz (default right)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (0 ok, 2 error)."""
    ap = _parser()
    args = ap.parse_args(argv)
    if args.elbow is not None and args.xyz is None:
        ap.error("argument --elbow: only applies with --xyz")
    try:
        point = teach_point(args.job, args.name, joints=args.joints, xyz=args.xyz, elbow=args.elbow)
    except (JobError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    a, b, z, w = point.q
    print(
        f"teach: {args.job}: point {args.name} = joints [{math.degrees(a):.4f} deg, {math.degrees(b):.4f} deg, "
        f"{z * 1e3:.4f} mm, {math.degrees(w):.4f} deg]"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
