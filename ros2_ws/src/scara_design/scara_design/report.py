"""Report of one run (Section V, Figs. 7-11): verdicts, plots, the arm in motion, one self-contained HTML page.

``scripts/report RUN_DIR [--compare OTHER ...]`` -> :func:`write_report` reads ``RUN_DIR/bag`` and
``RUN_DIR/summary.json`` and writes ``RUN_DIR/report/*.png``, ``verdicts.json`` and ``index.html``
(PNGs embedded as base64 data URIs, the animation inline: the page opens with no network and can be
mailed on its own); ``--compare`` also writes ``RUN_DIR/report/compare/`` (:mod:`scara_design.compare`).

The page: the verdict table (:mod:`scara_design.verdicts`), the arm in motion
(:mod:`scara_design.animation`), the plots of :data:`PLOTS` (:mod:`scara_design.figures`; titles name
a paper figure only when :func:`paper_case` recognises the run's job), the faults, every summary value.

=================== ======================================================================
motor_torque        K_t I_a per axis, rated and peak capacity noted (Fig. 7 for the fig7 job)
joint_position      desired and actual joint position of each moving axis (Fig. 8)
joint_velocity      desired and actual joint velocity of each moving axis (Fig. 8)
position_difference following error r_k - counts(k) in encoder counts (Fig. 9)
velocity_difference desired - actual joint velocity (Fig. 10)
tcp_error           end-effector X and Y error, and the settle window zoomed on the 0.05 mm band (Fig. 11)
motor_current       armature current K_t I_a / K_t, the drive's current limit noted
supply_voltage      mean voltage applied over each 0.2 ms period (from the PWM schedule) and duty
speed_command       speed command (D/A volts scaled to motor rad/s), motor speed and their difference
=================== ======================================================================

Faults of ``summary.json`` (``faults``: list of {time_s, unit, axis, kind, ...}) are marked on
every time axis. The desired state arrives every 16 ms; it is interpolated to the 1 ms actual
stamps with cubic Hermite interpolation of (q_des, qd_des) for position, linearly for velocity.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from scara_common.params import RobotParams, load_robot
from scara_main import jobs_dir

from scara_design.animation import animation_html
from scara_design.compare import write_compare
from scara_design.figures import PLOTS, plot_run
from scara_design.rundata import RunData, load_run, run_plan
from scara_design.traces import load_traces
from scara_design.verdicts import verdicts, verdicts_html

__all__ = ["PLOTS", "paper_case", "write_report", "main"]

# --------------------------------------------------------------------------- HTML


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            if k == "faults":
                continue
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list) and all(not isinstance(x, (dict, list)) for x in d):
        rows.append((prefix, ", ".join(_fmt(x) for x in d)))
    elif isinstance(d, list):
        for j, x in enumerate(d):
            rows += _flatten(x, f"{prefix}[{j}]")
    else:
        rows.append((prefix, _fmt(d)))
    return rows


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def paper_case(run_dir: Path, summary: dict[str, Any]) -> str | None:
    """``"fig7"`` / ``"fig8"`` when the run's job (``run_dir/job.yaml``, else summary ``job``) is the
    paper's case of that figure (the same points, start, motions and settle as the shipped job), else None."""
    jobs = jobs_dir()
    cand = [run_dir / "job.yaml", summary.get("job")]
    path = next((Path(c) for c in cand if c and Path(c).is_file()), None)
    if path is None:
        return None
    keys = ("points", "start", "motions", "settle")
    try:
        mine = yaml.safe_load(path.read_text())
        for case in ("fig7", "fig8"):
            ref = yaml.safe_load((jobs / f"{case}.yaml").read_text())
            if isinstance(mine, dict) and all(mine.get(k) == ref.get(k) for k in keys):
                return case
    except (OSError, yaml.YAMLError):
        return None
    return None


def _shown_path(value: Any, run_dir: Path) -> Any:
    """An absolute path as seen from the run directory (relative inside it, else the file name)."""
    if not isinstance(value, str) or not value.startswith("/"):
        return value
    p = Path(value)
    try:
        return str(p.resolve().relative_to(run_dir.resolve()))
    except ValueError:
        return p.name


def _shown(d: Any, run_dir: Path) -> Any:
    if isinstance(d, dict):
        return {k: _shown(v, run_dir) for k, v in d.items()}
    if isinstance(d, list):
        return [_shown(v, run_dir) for v in d]
    return _shown_path(d, run_dir)


CAPTIONS = {
    "motor_torque": "K_t I_a per axis on its own scale; rated and peak capacity (current limit x K_t) drawn when "
                    "near the signal, else named in the note.",
    "joint_position": "Desired (16 ms samples and interpolated) and actual joint position of each moving axis.",
    "joint_velocity": "Desired and actual joint velocity of each moving axis.",
    "position_difference": "Following error r_k - counts(k) in encoder counts (right axis: the joint angle it "
                           "amounts to); its maximum is the verdict table's following error.",
    "velocity_difference": "Desired - actual joint velocity at the 1 ms joint-state stamps.",
    "tcp_error": "X and Y error over the run; bottom: the settle window zoomed, with the 0.05 mm band, the "
                 "|error| (x, y, z) and where it enters the band for good.",
    "motor_current": "Armature current per axis on its own scale; the current limit drawn when near, else noted.",
    "supply_voltage": "Mean voltage of each 0.2 ms PWM schedule (dead and storage time included) and the commanded "
                      "duty x DCV.",
    "speed_command": "Left: speed command (held) and motor speed; right: their difference.",
}


def _degraded_html(run: RunData) -> list[str]:
    """The notice of a run whose bag lacks optional topics (an external drive): what is missing, what
    the summary and the plots did instead (summary ``degraded``, :attr:`RunData.derived`); [] if none."""
    esc = html.escape
    missing = run.summary.get("degraded") or {}
    if not missing and not run.derived:
        return []
    rows = [f"<li><b>{esc(t)}</b> missing: {esc(str(why))}</li>" for t, why in missing.items()]
    rows += [f"<li>plotted <b>{esc(k)}</b> from {esc(how)}</li>" for k, how in run.derived.items()]
    return ["<h2>Degraded: topics missing from the bag</h2>",
            "<p class='cap'>The driver did not publish these optional topics (docs/interfaces.md, "
            "\"Hardware drivers\"); plots of what they carry are empty.</p>", "<ul>", *rows, "</ul>"]


def _html(run: RunData, run_dir: Path, pngs: dict[str, Path], case: str | None) -> str:
    esc = html.escape
    s = run.summary
    job = _shown_path(str(s.get("job")), run_dir) if s.get("job") else "-"
    robot = _shown_path(str(s.get("robot_file") or run.params.source), run_dir)
    dur = run.t_joint[-1] if len(run.t_joint) else 0.0
    case_text = {"fig7": " (the paper's Fig. 7 case)", "fig8": " (the paper's Figs. 8-11 case)"}.get(case or "", "")
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>SCARA run report: {esc(run_dir.name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1100px}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}"
        "table.verdicts th{white-space:nowrap}table.verdicts td{font-family:monospace;font-size:0.8em}"
        "table.verdicts td:last-child{font-family:sans-serif;max-width:16em;color:#555}"
        "img{max-width:100%;border:1px solid #eee;margin:0.5em 0}.cap{color:#555;font-size:0.9em}</style>"
        "</head><body>",
        f"<h1>SCARA run report: {esc(run_dir.name)}</h1>",
        f"<p>job <b>{esc(str(job))}</b>{esc(case_text)}, robot <b>{esc(str(robot))}</b>, engine "
        f"{esc(str(s.get('engine', '-')))}, PWM {esc(str(s.get('pwm_mode', '-')))}; {dur:.4f} s simulated"
        f"{', <b>interrupted</b>' if s.get('interrupted') else ''}.</p>",
    ]
    parts += _degraded_html(run)
    parts.append("<h2>Verdicts</h2>")
    q_final = run.q[-1] if len(run.q) else None
    parts.append(verdicts_html(verdicts(s, run.params, q_final)) if s else "<p>(no summary.json)</p>")
    parts.append("<h2>The arm in motion</h2>")
    parts.append(animation_html(run))
    for name, path in pngs.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f"<h2>{esc(name.replace('_', ' '))}</h2><p class='cap'>{esc(CAPTIONS.get(name, ''))}</p>")
        parts.append(f"<img alt='{esc(name)}' src='data:image/png;base64,{data}'>")
    parts.append("<h2>Faults</h2>")
    if run.faults:
        keys = sorted({k for f in run.faults for k in f})
        parts.append("<table><tr>" + "".join(f"<th>{esc(k)}</th>" for k in keys) + "</tr>")
        for f in run.faults:
            parts.append("<tr>" + "".join(f"<td>{esc(_fmt(f.get(k, '')))}</td>" for k in keys) + "</tr>")
        parts.append("</table>")
    else:
        parts.append("<p>none</p>")
    rows = _flatten(_shown(s, run_dir)) if s else [("(no summary.json)", "")]
    parts.append("<details><summary>every summary.json value</summary><table><tr><th>key</th><th>value</th></tr>")
    parts += [f"<tr><td>{esc(k)}</td><td>{esc(v)}</td></tr>" for k, v in rows]
    parts.append("</table></details></body></html>")
    return "\n".join(parts)


def write_report(run_dir: str | Path, params: RobotParams | None = None, run: RunData | None = None) -> Path:
    """Write ``run_dir/report/{*.png, verdicts.json, index.html}``; return the HTML path.

    ``run`` (already loaded data) skips reading the bag; ``params`` overrides the robot file.
    """
    run_dir = Path(run_dir)
    run = run if run is not None else load_run(run_dir, params)
    out = run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    case = paper_case(run_dir, run.summary)
    plan = run_plan(run_dir, run.summary, run.params)
    pngs = plot_run(run, load_traces(run_dir / "bag", run.params), out, case, plan)
    if run.summary:
        v = verdicts(run.summary, run.params, run.q[-1] if len(run.q) else None)
        (out / "verdicts.json").write_text(json.dumps(v.to_dict(), indent=2, default=_fmt) + "\n")
    index = out / "index.html"
    index.write_text(_html(run, run_dir, pngs, case))
    return index


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/report", description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", help="run directory holding bag/ and summary.json")
    ap.add_argument("--robot", help="robot parameter file (default: RUN_DIR/robot.yaml or the paper's SCARA)")
    ap.add_argument("--compare", nargs="+", metavar="OTHER_RUN", default=[],
                    help="also compare RUN_DIR with these runs (RUN_DIR/report/compare/index.html)")
    a = ap.parse_args(argv)
    run_dir = Path(a.run_dir)
    for d in (run_dir, *map(Path, a.compare)):
        if not (d / "bag" / "metadata.yaml").is_file():
            what = "no such directory" if not d.is_dir() else "holds no recorded bag (bag/metadata.yaml)"
            print(f"error: {d}: {what}; give a run directory written by scripts/simulate", file=sys.stderr)
            return 2
    try:
        params = load_robot(a.robot) if a.robot else None
    except ValueError as exc:  # ParameterError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    path = write_report(run_dir, params)
    print(path)
    if a.compare:
        print(write_compare(run_dir, a.compare))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
