"""``scripts/simulate``: run a job on the ROS graph or in-process, write bag, summary.json, report.

    scripts/simulate [JOB.yaml] [--engine ros|inprocess] [--out DIR] [--pwm switched|averaged]
                     [--robot FILE] [--no-report] [--external-plant | --external-drive] [--compose NODES ...]
                     [--no-progress] [--fast] [--stall-timeout S]

Default job: the shipped Fig. 8 job (scara_main/jobs/fig8.yaml). Default out:
``runs/<job>-<engine>-<UTC timestamp>``. Default engine: ``ros`` when
``scara_bringup.launcher.run_ros`` exists, else ``inprocess``. ``--external-plant``: the graph
joins the running driver's domain, ``ROS_DOMAIN_ID`` (required; every other ROS run takes a free
domain of its own, printed on stderr and written to ``RUN_DIR/boundary.json``). ``--external-drive``:
the same for a hardware drive that replaces servo and plant (docs/interfaces.md, "Hardware
drivers"): only main, axis and the recorder start. The robot file and the job are
validated (and the job planned) before anything starts: on error the CLI prints
``error: <file>: <line/key>: <reason>``, exits 2 and leaves no run directory.
Exit status: 0 complete (also when a protection tripped: summary.json lists the faults),
1 run failed (a node died, the lockstep stalled, timeout), 2 bad input, 128 + signal number
when SIGINT (130) or SIGTERM (143) stopped the run: the bag is closed, summary.json says
``interrupted: true``, no report is written.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import Any

from scara_common.graph import link_delays
from scara_common.inputfile import ArgumentParser, InputError, check_output_dir, exit_status_help, make_output_dir
from scara_common.params import AXES, RobotParams, load_robot
from scara_design.report import write_report
from scara_design.summary import summarize_run
from scara_engine.compiled import run_compiled
from scara_engine.inprocess import run_inprocess
from scara_main import jobs_dir
from scara_main.controller import from_job_file
from scara_main.job import JobError, load_job_params

from scara_bringup.compose import parse_group
from scara_bringup.launcher import RosRunError, process_groups, run_ros

__all__ = ["main", "default_engine", "default_job", "format_summary"]

ROOT = Path(__file__).resolve().parents[4]


def default_job() -> Path:
    """The shipped Fig. 8 job file."""
    return jobs_dir() / "fig8.yaml"


def ros_available() -> bool:
    """rclpy is importable (the ROS engine's nodes need it; the launcher itself does not)."""
    return importlib.util.find_spec("rclpy") is not None


def default_engine() -> str:
    """``ros`` when ROS (rclpy) is available, else ``inprocess``."""
    return "ros" if ros_available() else "inprocess"


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a plain-text table (stdout)."""
    lines = []
    scalars = ["engine", "job", "pwm_mode", "sim_time_s", "wall_time_s", "real_time_factor", "final_tcp_error_mm",
               "interrupted", "bag"]
    for k in scalars:
        if k in s:
            lines.append(f"{k:<28} {_fmt(s[k])}")
    lines.append(f"{'faults':<28} {len(s.get('faults', []))}")
    rt = s.get("realtime")
    if isinstance(rt, dict):
        lines.append(f"{'realtime rtf (asked, kept)':<28} {_fmt(rt.get('rtf_requested'))}, "
                     f"{_fmt(rt.get('rtf_achieved'))}")
        lines.append(f"{'deadline misses / due':<28} {rt.get('misses')} / {rt.get('due')} "
                     f"(worst lateness {_fmt(rt.get('worst_lateness_us'))} us, overruns {rt.get('overruns')})")
    per_axis = [k for k, v in s.items() if isinstance(v, dict) and set(v) == set(AXES)]
    if per_axis:
        lines.append("")
        lines.append(f"{'per axis':<32} " + " ".join(f"{a:>10}" for a in AXES))
        units = {"final_joint_error": " (deg, Z mm)", "peak_joint_speed": " (deg/s, Z mm/s)"}
        for k in per_axis:
            label = k + units.get(k, "")
            lines.append(f"{label:<32} " + " ".join(f"{_fmt(s[k][a]):>10}" for a in AXES))
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="simulate", description=__doc__.split("\n\n")[0], epilog=exit_status_help(
        "1 the run failed (a node died, the lockstep stalled)", "130 / 143 stopped by SIGINT / SIGTERM"))
    ap.add_argument("job", nargs="?", help="job file (default: the shipped fig8 job)")
    ap.add_argument("--engine", choices=("ros", "inprocess"), help="default: ros if available, else inprocess")
    ap.add_argument("--out", help="run directory (default: runs/<job>-<engine>-<UTC timestamp>)")
    ap.add_argument("--pwm", choices=("switched", "averaged"), default="switched", help="plant PWM fidelity")
    ap.add_argument("--robot", help="robot parameter file (default: the job's robot, else the paper's SCARA)")
    ap.add_argument("--no-report", action="store_true", help="skip the HTML/PNG report")
    ap.add_argument("--external-plant", action="store_true", help="ROS engine: a driver stands in for the plant")
    ap.add_argument("--external-drive", action="store_true",
                    help="ROS engine: a hardware drive stands in for servo and plant (speed command in, encoder out)")
    ap.add_argument("--compose", action="append", default=[], metavar="NODES",
                    help="ROS engine: run these nodes in one process, e.g. servo,plant or all (repeatable: one "
                         "process per --compose); the others each in their own")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    ap.add_argument("--fast", action="store_true",
                    help="inprocess engine: the compiled twin (same messages in the bag, faster; no Ctrl-C mid-run)")
    ap.add_argument("--link-delay", action="append", default=[], metavar="BLOCK.INPUT=TICKS",
                    help="a fixed link delay, e.g. plant.pwm=2 or servo.speed_command=3: a command computed "
                         "from the samples of tick k takes effect at k + TICKS (any engine; repeatable)")
    ap.add_argument("--realtime", action="store_true",
                    help="ROS engine: run against the wall clock (the plant's process keeps time, late commands "
                         "are deadline misses, reported in summary.json); give the links delays to meet them")
    ap.add_argument("--rtf", type=float, default=None, metavar="R",
                    help="with --realtime: the real-time factor of the wall clock (default 1.0; 0.5 = half speed)")
    ap.add_argument("--rt-priority", type=int, default=None, metavar="P",
                    help="with --realtime: run the node processes on SCHED_FIFO priority P (1..98) once they tick, "
                         "the recorder at P - 1, the launcher at P + 1 (default: the normal scheduler)")
    ap.add_argument("--stall-timeout", type=float, default=None, metavar="S",
                    help="ROS engine: wall seconds without a recorded message that count as a stalled lockstep "
                         "(default 5)")
    return ap


def parse_delays(items: list[str]) -> dict[str, int]:
    """``["plant.pwm=2", ...]`` -> ``{"plant.pwm": 2}`` checked (scara_common.graph.link_delays)."""
    spec: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not value.strip().lstrip("-").isdigit():
            raise ValueError(f"{item!r}: expected BLOCK.INPUT=TICKS (an integer), e.g. plant.pwm=2")
        if key.strip() in spec:
            raise ValueError(f"{key.strip()} given twice")
        spec[key.strip()] = int(value)
    return link_delays(spec)


def _validate(job: Path, robot: str | None) -> tuple[RobotParams, Any]:
    """Load the robot, load and plan the job; raises ParameterError / JobError."""
    params = load_robot(robot) if robot is not None else load_job_params(job)
    _, plan, main = from_job_file(job, params)
    return params, main


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    engine = args.engine or default_engine()
    job = Path(args.job) if args.job else default_job()

    try:
        if job.is_dir():
            raise JobError(job, None, "<file>", "is a directory, not a job file")
        if not job.is_file():
            raise JobError(job, None, "<file>", "no such job file")
        params, _ = _validate(job, args.robot)
    except InputError as exc:   # ParameterError, JobError, PlanError
        return _fail(str(exc))
    except ValueError as exc:  # anything else the loaders or planner reject
        return _fail(f"{job}: <job>: {exc}")

    if args.fast and engine != "inprocess":
        return _fail("--fast: only with --engine inprocess")
    external = "--external-drive" if args.external_drive else "--external-plant" if args.external_plant else None
    if args.external_plant and args.external_drive:
        return _fail("--external-plant, --external-drive: give one (a drive replaces the plant too)")
    if external and engine != "ros":
        return _fail(f"{external}: only with --engine ros")
    domain_id = None
    if external:   # the driver is already running: the graph joins its domain
        raw = os.environ.get("ROS_DOMAIN_ID", "")
        if not raw.strip().isdigit() or not 0 <= int(raw) <= 232:
            return _fail(f"{external}: set ROS_DOMAIN_ID (0..232) to the domain of the running driver, "
                         f"got {raw!r}")
        domain_id = int(raw)
    try:
        delays = parse_delays(args.link_delay)
    except ValueError as exc:
        return _fail(f"--link-delay: {exc}")
    if args.realtime and engine != "ros":
        return _fail("--realtime: only with --engine ros")
    if args.rtf is not None and not args.realtime:
        return _fail("--rtf: only with --realtime")
    if args.rt_priority is not None and (not args.realtime or not 1 <= args.rt_priority <= 98):
        return _fail(f"--rt-priority: 1..98 with --realtime, got {args.rt_priority}")
    rtf = 1.0 if args.rtf is None else args.rtf
    if not (math.isfinite(rtf) and 0 < rtf <= 100):
        return _fail(f"--rtf: must be a number in (0, 100], got {args.rtf}")
    if args.stall_timeout is not None and not args.stall_timeout > 0:
        return _fail(f"--stall-timeout: must be > 0 s, got {args.stall_timeout}")
    compose: list[tuple[str, ...]] = []
    if args.compose:
        if engine != "ros":
            return _fail("--compose: only with --engine ros")
        try:
            compose = [parse_group(g) for g in args.compose]
            process_groups(compose, external_plant=args.external_plant, external_drive=args.external_drive)
        except ValueError as exc:
            return _fail(f"--compose: {exc}")
    if engine == "ros" and not ros_available():
        return _fail("--engine ros: rclpy is not importable (run scripts/setup, or use --engine inprocess)")

    if args.out is not None:
        out = Path(args.out)
    else:
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
        out = ROOT / "runs" / f"{job.stem}-{engine}-{stamp}"
    try:   # a run directory that cannot be created or written is refused before anything starts
        check_output_dir(args.out if args.out is not None else out, "--out")
    except InputError as exc:
        return _fail(str(exc))
    if (out / "bag").exists():
        return _fail(f"{out}: --out: already holds a bag; choose another --out")
    try:
        make_output_dir(out, "--out")
    except InputError as exc:
        return _fail(str(exc))

    progress = not args.no_progress
    if engine == "ros":
        extra: dict[str, Any] = {} if args.stall_timeout is None else {"stall_timeout_s": args.stall_timeout}
        if args.realtime:
            extra.update(realtime=True, rtf=rtf, realtime_priority=args.rt_priority or 0)
        try:
            res = run_ros(job, args.robot, out, pwm_mode=args.pwm, external_plant=args.external_plant,
                          compose=compose, progress=progress, domain_id=domain_id, delays=delays,
                          external_drive=args.external_drive, **extra)
        except RosRunError as exc:   # nothing ran: e.g. the driver's domain is locked by another run
            print(f"error: ROS run failed: {exc}", file=sys.stderr)
            return 1
        summary, ok, interrupted = res.summary, res.returncode == 0, res.interrupted
        stop_signal = res.stop_signal
        if res.failed_node is not None or (res.returncode != 0 and stop_signal is None):
            print(f"error: ROS run failed: node {res.failed_node or '-'}: {res.message}", file=sys.stderr)
    else:
        run = run_compiled if args.fast else run_inprocess
        res = run(job, params=params, out_dir=out, mode=args.pwm, progress=progress, robot_file=args.robot,
                  delays=delays)
        summary, ok, interrupted = summarize_run(res), True, res.interrupted
        stop_signal = getattr(res, "stop_signal", None)
    if stop_signal is not None:
        print(f"interrupted by {signal.Signals(stop_signal).name}: bag closed, summary.json marked interrupted",
              file=sys.stderr)

    if stop_signal is None and not args.no_report and (out / "bag" / "metadata.yaml").exists():
        try:
            html = write_report(out)
            print(f"report: {html}", file=sys.stderr)
        except Exception as exc:  # noqa: BLE001 - a broken report must not lose the run
            print(f"warning: report failed: {exc}", file=sys.stderr)
    if not summary and (out / "summary.json").exists():
        summary = json.loads((out / "summary.json").read_text())
    if summary:
        print(format_summary(summary))
    print(f"run: {out}", file=sys.stderr)
    if stop_signal is not None and not (ok and not interrupted):
        return 128 + int(stop_signal)
    return 0 if ok and not interrupted else 1


if __name__ == "__main__":
    sys.exit(main())
