"""The in-process engine: the four units and the plant composed in one process.

The reference the ROS graph reproduces message by message: every message a node publishes is
produced here by the same scara_common.msgfields encoder from the same core output, and written to
``out_dir/bag`` (MCAP) through :class:`scara_record.bag.BagWriter`.

Schedule (docs/architecture.md, "Update order"), ticks k = 0 .. end_tick inclusive:

1. plant sense -> /scara/sensors (every tick); k % 5 == 0: /scara/joint_states,
   /scara/motor_states, /clock of Y(t_k); k == 0: /robot_description (log time 0)
2. main (k % 80 == 0) -> /scara/position_setpoint, /scara/payload, /scara/desired_joint_states;
   the payload goes to the plant for [t_k, ...)
3. axis (k % 8 == 0) on Sensors(k) and the setpoint of the period -> /scara/speed_command
4-5. servo (every tick; speed loop k % 5 == 0) -> /scara/pwm; k % 5 == 0: /scara/current_command
6. plant advance over the schedule's fine time intervals (not at end_tick: the run stops there)

/diagnostics: each unit publishes one DiagnosticArray with its ``status()`` right after its own
step at the ticks of its grid that are multiples of 500: servo and plant every 500 ticks,
axis every lcm(8, 500) = 1000, main every lcm(80, 500) = 2000 ticks, and also at the tick of
its own step on which a fault appeared (``faults`` grew or ``disabled_by`` was set).

Faults (docs/faults.md, "Integration"): at main tick k > 0 the measured position of the
previous main tick, counts_to_joint(sensors(k - 80)), is checked against the soft limits
(``MainController.check_measured``) before ``main.step(k)`` (the ROS main node is one period
ahead: it checks sensors 80n, then computes setpoint 80(n+1)); an axis command with
``enabled`` False disables the servo before its step of the same tick (PWM off).

Every block runs at end_tick, so each topic has exactly floor(end_tick / P) + 1 messages
(``scara_bringup.launcher.expected_counts`` of the ROS graph gives the same numbers), /diagnostics
plus one array per unit and tick at which a fault appeared.
"""

from __future__ import annotations

import shutil
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scara_axis.controller import AxisController
from scara_common import msgfields as wire
from scara_common.kinematics import counts_to_joint
from scara_common.params import RobotParams, overlay_base, standalone_robot_text
from scara_common.timebase import DIAGNOSTICS_TICKS, JOINT_STATE_TICKS, MAIN_TICKS, POSITION_TICKS, TICK_NS
from scara_main.controller import MainController, from_job_file
from scara_main.planner import Plan
from scara_plant.plant import Plant
from scara_plant.robot import Robot
from scara_record.bag import BagWriter
from scara_servo.driver import ServoDriver

from scara_engine.progress import Progress

__all__ = ["RunResult", "Cores", "build_cores", "plant_status", "fault_mark", "run_cores", "run_inprocess", "ENGINE"]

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


@dataclass
class Cores:
    """The composed blocks of one run."""

    params: RobotParams
    plan: Plan
    main: MainController
    axis: AxisController
    servo: ServoDriver
    plant: Plant


def build_cores(params: RobotParams, plan: Plan, *, mode: str = "switched", implementation: str = "fast") -> Cores:
    """Main, axis, servo and plant for a plan: plant at the plan's start, payload of t = 0.

    The axis controller interpolates S_0 from S_-1 = the start position in counts
    (``MainController.initial_counts``, docs/architecture.md step 3).
    """
    main = MainController(params, plan)
    return Cores(
        params=params,
        plan=plan,
        main=main,
        axis=AxisController(params, start_counts=main.initial_counts),
        servo=ServoDriver(params),
        plant=Plant(params, q0=plan.q_start, payload_kg=plan.payload_at(0.0), mode=mode,
                    implementation=implementation),
    )


def plant_status(plant: Plant) -> dict[str, str]:
    """/diagnostics values of the plant unit (the Plant core has no ``status()`` of its own)."""
    status = getattr(plant, "status", None)
    if callable(status):
        return status()
    js = plant.joint_state()
    return {
        "tick": str(plant.tick),
        "mode": plant.mode,
        "payload_kg": f"{plant.payload_kg:g}",
        "q": ", ".join(f"{v:.6g}" for v in js.q),
        "current_A": ", ".join(f"{v:.6g}" for v in js.i_A),
    }


def fault_mark(core: Any) -> tuple[int, bool]:
    """What makes a unit publish /diagnostics off its grid: (number of faults, disabled from outside)."""
    return len(core.faults), core.disabled_by is not None


def run_cores(cores: Cores, write: Callable[[wire.WireMsg], None], *, end_tick: int | None = None,
              progress: Progress | None = None, stop: Callable[[], bool] = lambda: False) -> int:
    """Run ticks 0..end_tick (default: the plan's end) in the architecture's order; returns the last tick run.

    ``write`` receives every message in publication order. ``stop()`` is polled every
    80 ticks; when true the run ends after the current tick (interrupted).
    """
    main, axis, servo, plant = cores.main, cores.axis, cores.servo, cores.plant
    params = cores.params
    end = main.end_tick if end_tick is None else int(end_tick)
    enc_sensors, enc_pwm = wire.encode_sensors, wire.encode_pwm
    setpoint = None
    main_counts = None        # encoder counts of the previous main tick (measured soft-limit check)
    marks = {u: fault_mark(core) for u, core in (("main", main), ("axis", axis), ("servo", servo), ("plant", plant))}

    def changed(unit: str, core: Any) -> bool:
        m = fault_mark(core)
        if m != marks[unit]:
            marks[unit] = m
            return True
        return False

    k = 0
    write(wire.encode_robot_description(Robot(params).urdf(cores.plan.payload_at(0.0))))
    while True:
        # 1. plant sense
        sensors = plant.sense(k)
        write(enc_sensors(sensors))
        if k % JOINT_STATE_TICKS == 0:
            js = plant.joint_state()
            write(wire.encode_joint_states(k, js.q, js.qd, js.tau_link))
            write(wire.encode_motor_states(k, js.theta_m, js.omega_m, js.tau_m))
            write(wire.encode_clock(k))
        diag = k % DIAGNOSTICS_TICKS == 0
        # 2. main controller (measured soft limits of the previous main sample first)
        if k % MAIN_TICKS == 0:
            if main_counts is not None and not main.safe_state:
                main.check_measured(k - MAIN_TICKS, counts_to_joint(params, main_counts))
            main_counts = sensors.counts
            setpoint = main.step(k)
            write(wire.encode_setpoint(setpoint))
            write(wire.encode_payload(setpoint))
            write(wire.encode_desired(setpoint))
            plant.set_payload(setpoint.payload_kg)
            if changed("main", main) or diag:
                write(wire.encode_node_diagnostics(k, wire.NODE_MAIN, main.status()))
        # 3. axis controller; a tripped axis disables the servo from this tick on
        volts = None
        if k % POSITION_TICKS == 0:
            cmd = axis.step(k, sensors.counts, setpoint if k % MAIN_TICKS == 0 else None)
            write(wire.encode_speed_command(cmd))
            volts = cmd.volts
            if not cmd.enabled and not servo.safe_state:
                servo.disable()
            if changed("axis", axis) or diag:
                write(wire.encode_node_diagnostics(k, wire.NODE_AXIS, axis.status()))
        # 4-5. servo driver
        sched = servo.step(k, sensors, volts)
        if k % servo.speed_ticks == 0:
            write(wire.encode_current_command(k, servo.speed_rad_s, servo.current_command_A))
        write(enc_pwm(sched))
        if changed("servo", servo) or diag:
            write(wire.encode_node_diagnostics(k, wire.NODE_SERVO, servo.status()))
        if changed("plant", plant) or diag:
            write(wire.encode_node_diagnostics(k, wire.NODE_PLANT, plant_status(plant)))
        if k >= end:
            break
        if k % MAIN_TICKS == 0:
            if progress is not None:
                progress.update(k * TICK_NS * 1e-9)
            if stop():
                break
        # 6. plant advance
        plant.advance(k, sched)
        k += 1
    return k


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
                  implementation: str = "fast") -> RunResult:
    """Run a job (path of a job YAML, or a :class:`Plan`) in-process; the bag in ``out_dir/bag``.

    ``params``: robot (default: the job's own robot file). ``end_tick``: stop earlier than the
    plan's end (tests). SIGINT/SIGTERM stop the run after the current 16 ms period: the bag is
    closed cleanly and the result says ``interrupted``.
    """
    prm, plan, job_path, out, bag_path = _prepare_run(job, params, out_dir, robot_file)
    cores = build_cores(prm, plan, mode=mode, implementation=implementation)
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
        with BagWriter(bag_path, custom_data={"engine": ENGINE, "pwm_mode": mode}) as writer:
            last = run_cores(cores, writer.write, end_tick=end, progress=bar, stop=lambda: stop_flag["stop"])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        wall = time.perf_counter() - t0
        bar.close(max(last, 0) * TICK_NS * 1e-9)
    interrupted = last < end
    return RunResult(out, bag_path, end, last, wall, interrupted, prm, job_path, robot_file or prm.source, mode,
                     stop_signal=stop_flag["signal"])
