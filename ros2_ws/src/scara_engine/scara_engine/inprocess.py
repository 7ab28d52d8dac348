"""The in-process engine: the four units and the plant composed in one process, step by step.

The reference the ROS graph reproduces message by message: the blocks run on their declared
schedules in the derived update order (scara_engine.graph, scara_common.composition.Runner),
every message is encoded by scara_common.msgfields from the block's output value and written to
``out_dir/bag`` (MCAP) through :class:`scara_record.bag.BagWriter` in publication order:

1. plant outputs of Y(t_k): /robot_description (k = 0, log time 0), /scara/sensors; every 5 ticks
   /scara/joint_states, /scara/motor_states, /clock
2. main (k % 80 == 0, on the sensors of k - 80): /scara/position_setpoint, /scara/payload,
   /scara/desired_joint_states
3. axis (k % 8 == 0): /scara/speed_command
4-5. servo (every tick): /scara/current_command (k % 5 == 0), /scara/pwm
6. plant update: takes the payload and PWM of k, integrates [t_k, t_k+1) (not at the end tick)

/diagnostics: each block publishes its ``status()`` right after its step on its grid
(lcm(period, 500) ticks: servo and plant 500, axis 1000, main 2000) and on the step at which a
fault appeared (scara_common.schedule.FaultMark); the plant's in its update phase, after taking
the inputs of k. Every block runs at the end tick, so each topic has
``scara_common.schedule.expected_counts`` messages (plus one /diagnostics per trip).
"""

from __future__ import annotations

import shutil
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scara_common import msgfields
from scara_common.composition import Runner
from scara_common.params import RobotParams, overlay_base, standalone_robot_text
from scara_common.timebase import MAIN_TICKS, TICK_NS
from scara_main.controller import from_job_file
from scara_main.planner import Plan
from scara_record.bag import BagWriter

from scara_engine.graph import Cores, build_cores
from scara_engine.progress import Progress

__all__ = ["RunResult", "Cores", "build_cores", "run_cores", "run_inprocess", "ENGINE"]

ENGINE = "inprocess"
BAG_DIR = "bag"


@dataclass
class RunResult:
    """Outcome of an in-process run: where it went, how far it got, how long it took.

    Everything :func:`scara_design.summary.summarize_run` needs to write summary.json from the bag.
    """

    run_dir: Path
    bag: Path
    end_tick: int
    last_tick: int
    wall_time_s: float
    interrupted: bool
    params: RobotParams
    job_path: str | None
    robot_file: str | Path | None
    pwm_mode: str
    engine: str = "inprocess"
    stop_signal: int | None = None    # SIGINT / SIGTERM that stopped the run, if any
    summary: dict[str, Any] = field(default_factory=dict)   # set by scara_design.summary.summarize_run


def run_cores(cores: Cores, write: Callable[[msgfields.WireMsg], None], *, end_tick: int | None = None,
              progress: Progress | None = None, stop: Callable[[], bool] = lambda: False) -> int:
    """Run ticks 0..end_tick (default: the plan's end) on the schedule; returns the last tick run.

    ``write`` receives every message in publication order. ``stop()`` is polled every 80 ticks;
    when true the run ends after the current tick's outputs (interrupted).
    """
    end = cores.main.end_tick if end_tick is None else int(end_tick)
    encode = msgfields.encode

    def emit(topic: str, stamp: int, value: Any) -> None:
        write(encode(topic, stamp, value))

    def stopping(k: int) -> bool:
        if k % MAIN_TICKS:
            return False
        if progress is not None:
            progress.update(k * TICK_NS * 1e-9)
        return stop()

    runner = Runner(cores.blocks, emit, last=end, schedules=cores.schedules)
    runner.pump(stopping)
    return runner.last if runner.last is not None else end


def _custom(mode: str, delays: Mapping[str, int], **extra: str) -> dict[str, str]:
    """The bag's custom data: engine, PWM mode, link delays (when any)."""
    out = {"engine": ENGINE, "pwm_mode": mode, **extra}
    if delays:
        out["link_delay_ticks"] = ",".join(f"{k}={v}" for k, v in sorted(delays.items()))
    return out


def _load(job: Any, params: RobotParams | None) -> tuple[RobotParams, Plan, str | None]:
    if isinstance(job, Plan):
        return job.params, job, None
    prm, plan, _ = from_job_file(job, params)
    return prm, plan, str(job)


def _prepare_run(job: Any, params: RobotParams | None, out_dir: str | Path, robot_file: str | Path | None
                 ) -> tuple[RobotParams, Plan, str | None, Path, Path]:
    """Load the job, create ``out_dir`` and copy the robot and job files into it (both engines).

    A robot overlay is copied merged with its base, so ``out_dir/robot.yaml`` stands on its own.
    """
    prm, plan, job_path = _load(job, params)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for src, name in ((robot_file if robot_file is not None else prm.source, "robot.yaml"), (job_path, "job.yaml")):
        dst = out / name
        if src is not None and Path(src).is_file() and not (dst.exists() and dst.samefile(src)):
            if name == "robot.yaml" and overlay_base(src) is not None:
                dst.write_text(standalone_robot_text(src))
            else:
                shutil.copyfile(src, dst)
    return prm, plan, job_path, out, out / BAG_DIR


def run_inprocess(job: Any, *, params: RobotParams | None = None, out_dir: str | Path, mode: str = "switched",
                  progress: bool = True, end_tick: int | None = None, robot_file: str | Path | None = None,
                  implementation: str = "fast", delays: Mapping[str, int] | None = None) -> RunResult:
    """Run a job (path of a job YAML, or a :class:`Plan`) in-process; the bag in ``out_dir/bag``.

    ``params``: robot (default: the job's own robot file). ``end_tick``: stop earlier than the
    plan's end (tests). ``delays``: link delays in ticks (``{"plant.pwm": 2}``,
    scara_common.graph.link_delays). SIGINT/SIGTERM stop the run after the current 16 ms period:
    the bag is closed cleanly and the result says ``interrupted``.
    """
    prm, plan, job_path, out, bag_path = _prepare_run(job, params, out_dir, robot_file)
    cores = build_cores(prm, plan, mode=mode, implementation=implementation, delays=delays)
    end = cores.main.end_tick if end_tick is None else int(end_tick)
    bar = Progress(end * TICK_NS * 1e-9, label="inprocess", enabled=progress)
    stop_flag: dict[str, Any] = {"stop": False, "signal": None}

    def on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
        stop_flag["stop"] = True
        stop_flag["signal"] = stop_flag["signal"] or signum

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    except ValueError:  # not the main thread: no signal handling
        previous = {}
    t0 = time.perf_counter()
    last = -1
    try:
        with BagWriter(bag_path, custom_data=_custom(mode, cores.delays)) as writer:
            last = run_cores(cores, writer.write, end_tick=end, progress=bar, stop=lambda: stop_flag["stop"])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        wall = time.perf_counter() - t0
        bar.close(max(last, 0) * TICK_NS * 1e-9)
    interrupted = last < end
    return RunResult(out, bag_path, end, last, wall, interrupted, prm, job_path, robot_file or prm.source, mode,
                     stop_signal=stop_flag["signal"])
