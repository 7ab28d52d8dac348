"""Run the ROS 2 graph: recorder + main, axis, servo, plant as processes (no ros2 launch here).

:func:`run_ros` picks a free ROS domain (lock file per id), starts the recorder, then the
nodes (each in its own process group, log in ``out_dir/logs/``), shows progress in
simulated time from the recorder's progress file, and ends when the recorder holds every
expected message (:func:`expected_counts`, from the multirate schedule). Then it stops every
process by PID (SIGINT, SIGKILL after a grace period) and writes ``summary.json``
(:func:`scara_sim.summary.summarize`, engine "ros"). If a node dies, the run stops within
5 s naming it. No process is left behind (``try/finally`` plus ``atexit``).
"""

from __future__ import annotations

import atexit
import fcntl
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from scara_common import contract as c
from scara_common.params import RobotParams, load_robot
from scara_common.timebase import (
    DIAGNOSTICS_TICKS,
    JOINT_STATE_TICKS,
    MAIN_TICKS,
    POSITION_TICKS,
    SPEED_TICKS,
    tick_s,
)

from scara_sim.progress import Progress

__all__ = ["RosRunResult", "RosRunError", "run_ros", "expected_counts", "DomainLock", "stop_processes", "NODES"]

NODES = ("main", "axis", "servo", "plant")
MODULES = {"main": "scara_main.node", "axis": "scara_axis.node", "servo": "scara_servo.node",
           "plant": "scara_plant.node", "recorder": "scara_sim.recorder_node"}
GRACE_S = 3.0
POLL_S = 0.05


class RosRunError(RuntimeError):
    """The ROS graph failed (a node died, start-up failed, timeout)."""


@dataclass
class RosRunResult:
    """Outcome of :func:`run_ros`."""

    run_dir: Path
    bag: Path
    returncode: int                       # 0: complete; 1: a node died / timeout
    wall_time_s: float
    end_tick: int
    interrupted: bool
    failed_node: str | None = None
    message: str = ""
    summary: dict[str, Any] = field(default_factory=dict)
    domain_id: int = -1
    cpu_s: dict[str, float] = field(default_factory=dict)   # CPU time (user + system) per process
    pids: dict[str, int] = field(default_factory=dict)
    last_tick: int = -1                   # last /clock tick the recorder reported


def expected_counts(stop_tick: int, end_tick: int, *, main_ticks: int = MAIN_TICKS,
                    position_ticks: int = POSITION_TICKS, speed_ticks: int = SPEED_TICKS,
                    external_plant: bool = False) -> dict[str, int]:
    """Messages per topic of a complete run that ends at ``stop_tick`` (plan end ``end_tick``).

    Every block runs at each tick of its grid in [0, stop_tick] (the in-process engine's
    schedule). External plant: the plant-only topics are not counted.
    """
    s = stop_tick
    if not 0 <= s <= end_tick:
        raise ValueError(f"stop_tick must be in [0, {end_tick}], got {s}")
    n_main = s // main_ticks + 1
    out = {
        c.TOPIC_SENSORS: s + 1,
        c.TOPIC_PWM: s + 1,
        c.TOPIC_CURRENT_COMMAND: s // speed_ticks + 1,
        c.TOPIC_SPEED_COMMAND: s // position_ticks + 1,
        c.TOPIC_SETPOINT: n_main,
        c.TOPIC_PAYLOAD: n_main,
        c.TOPIC_DESIRED: n_main,
    }
    if not external_plant:
        main_diag = math.lcm(main_ticks, DIAGNOSTICS_TICKS)
        axis_diag = math.lcm(position_ticks, DIAGNOSTICS_TICKS)
        out.update({
            c.TOPIC_CLOCK: s // JOINT_STATE_TICKS + 1,
            c.TOPIC_JOINT_STATES: s // JOINT_STATE_TICKS + 1,
            c.TOPIC_MOTOR_STATES: s // JOINT_STATE_TICKS + 1,
            c.TOPIC_ROBOT_DESCRIPTION: 1,
            c.TOPIC_DIAGNOSTICS: 2 * (s // DIAGNOSTICS_TICKS + 1) + s // axis_diag + 1
            + (n_main - 1) * main_ticks // main_diag + 1,
        })
    return out


class DomainLock:
    """Exclusive ROS_DOMAIN_ID for this process: flock on ``$TMPDIR/scara_ros_domains/<id>.lock``."""

    LOW, HIGH = 20, 100   # Fast DDS ports stay below 65535 for ids up to 232; keep clear of 0

    def __init__(self, domain_id: int | None = None) -> None:
        d = Path(tempfile.gettempdir()) / "scara_ros_domains"
        d.mkdir(exist_ok=True)
        ids = [domain_id] if domain_id is not None else random.sample(range(self.LOW, self.HIGH + 1),
                                                                       self.HIGH - self.LOW + 1)
        for i in ids:
            f = open(d / f"{i}.lock", "w")  # noqa: SIM115 (held for the run)
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self.id, self._f = i, f
            return
        raise RosRunError(f"no free ROS domain id in {ids[:3]}...")

    def release(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def start_node(which: str, ros_args: list[str], env: dict[str, str], log: IO[bytes]) -> subprocess.Popen:
    """Start one node (``python -m <module> --ros-args ...``) in its own process group."""
    cmd = [sys.executable, "-m", MODULES[which], "--ros-args", *ros_args]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def _reap(p: subprocess.Popen, cpu: dict[int, float]) -> bool:
    """Non-blocking wait4: True (and returncode, CPU seconds recorded) once ``p`` has exited."""
    if p.returncode is not None:
        return True
    try:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
    except ChildProcessError:   # reaped elsewhere
        return p.poll() is not None
    if pid == 0:
        return False
    p.returncode = os.waitstatus_to_exitcode(status)
    cpu[p.pid] = ru.ru_utime + ru.ru_stime
    return True


def stop_processes(procs: dict[str, subprocess.Popen], grace_s: float = GRACE_S,
                   cpu: dict[int, float] | None = None) -> dict[str, int]:
    """SIGINT each live process (by PID), SIGKILL what is left after ``grace_s``; return exit codes.

    ``cpu`` (pid -> CPU seconds, user + system) is filled for the processes reaped here.
    """
    cpu = {} if cpu is None else cpu
    for p in procs.values():
        if not _reap(p, cpu):
            try:
                p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace_s
    while not all(_reap(p, cpu) for p in procs.values()) and time.monotonic() < deadline:
        time.sleep(0.02)
    for p in procs.values():
        if not _reap(p, cpu):
            p.kill()
            p.wait()
    return {name: p.returncode for name, p in procs.items()}


def _p(name: str, value: Any) -> list[str]:
    if isinstance(value, bool):
        value = "true" if value else "false"
    return ["-p", f"{name}:={value}"]


def _read_progress(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_ros(job_path: str | Path, robot_path: str | Path | None, out_dir: str | Path, pwm_mode: str = "switched",
            external_plant: bool = False, progress: bool = True, timeout_s: float | None = None, *,
            stop_tick: int | None = None, domain_id: int | None = None, summarize: bool = True) -> RosRunResult:
    """Run ``job_path`` on the ROS graph into ``out_dir`` (``bag/``, ``logs/``, ``summary.json``).

    ``timeout_s`` (wall): default 60 s + 20x the simulated length. ``stop_tick``: end earlier
    than the plan (tests). ``external_plant``: start everything but the plant and wait for a
    driver on the contract topics (docs/ros.md). Returns :class:`RosRunResult`; never raises
    for a node failure (``returncode`` 1, ``failed_node``).
    """
    from scara_main.controller import from_job_file
    from scara_main.job import load_job_params

    job_path = Path(job_path)
    params: RobotParams = load_robot(robot_path) if robot_path is not None else load_job_params(job_path)
    _, _, main = from_job_file(job_path, params)
    end_tick = main.end_tick
    stop = end_tick if stop_tick is None else int(stop_tick)
    t = params.timing
    expected = expected_counts(stop, end_tick, main_ticks=t.main_ticks, position_ticks=t.position_ticks,
                               speed_ticks=t.speed_ticks, external_plant=external_plant)
    timeout = 60.0 + 20.0 * tick_s(stop) if timeout_s is None else float(timeout_s)

    run_dir = Path(out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    bag = run_dir / "bag"
    if bag.exists():
        raise RosRunError(f"{bag} already exists")
    logs = run_dir / "logs"
    logs.mkdir(exist_ok=True)
    progress_file = run_dir / "recorder_progress.json"
    progress_file.unlink(missing_ok=True)

    lock = DomainLock(domain_id)
    env = ros_env(lock.id)
    procs: dict[str, subprocess.Popen] = {}
    files: list[IO[bytes]] = []
    atexit_hook = lambda: stop_processes(procs, 1.0)  # noqa: E731
    atexit.register(atexit_hook)
    common = [*_p("use_sim_time", True), *_p("record", True)]
    if robot_path is not None:
        common += _p("robot_file", Path(robot_path).resolve())
    node_args = {
        "main": common + _p("job", job_path.resolve()) + _p("stop_tick", stop),
        "axis": common + _p("job", job_path.resolve()),
        "servo": list(common),
        "plant": common + _p("job", job_path.resolve()) + _p("pwm_mode", pwm_mode) + _p("stop_tick", stop),
    }
    bar = Progress(tick_s(stop), label="ros", enabled=progress)
    failed, message, interrupted = None, "", False
    t0 = time.perf_counter()
    last_tick = -1
    cpu: dict[int, float] = {}
    try:
        def launch(which: str, args: list[str]) -> None:
            f = open(logs / f"{which}.log", "wb")  # noqa: SIM115 (closed in finally)
            files.append(f)
            procs[which] = start_node(which, args, env, f)

        launch("recorder", _p("out", bag.resolve()) + _p("progress_file", progress_file.resolve()))
        deadline = time.monotonic() + 30.0
        while _read_progress(progress_file) is None:
            if procs["recorder"].poll() is not None or time.monotonic() > deadline:
                raise RosRunError("the recorder did not start (see logs/recorder.log)")
            time.sleep(POLL_S)
        for name in NODES:
            if name == "plant" and external_plant:
                continue
            launch(name, node_args[name])
        deadline = time.monotonic() + timeout
        while True:
            dead = [n for n, p in procs.items() if _reap(p, cpu)]
            if dead:
                failed = dead[0]
                message = f"node {failed} exited with code {procs[failed].returncode} (see {logs / (failed + '.log')})"
                break
            prog = _read_progress(progress_file)
            if prog is not None:
                last_tick = max(last_tick, int(prog.get("clock_tick", -1)))
                bar.update(tick_s(max(last_tick, 0)))
                counts = prog.get("counts", {})
                if all(counts.get(k, 0) >= n for k, n in expected.items()):
                    break
            if time.monotonic() > deadline:
                interrupted = True
                message = f"timeout after {timeout:.0f} s at simulated tick {last_tick}"
                break
            time.sleep(POLL_S)
    finally:
        wall = time.perf_counter() - t0
        rec = procs.pop("recorder", None)
        codes = stop_processes(procs, cpu=cpu)
        if rec is not None:
            codes["recorder"] = stop_processes({"recorder": rec}, 2 * GRACE_S, cpu=cpu)["recorder"]
            procs["recorder"] = rec
        atexit.unregister(atexit_hook)
        for f in files:
            f.close()
        lock.release()
        bar.close(tick_s(max(last_tick, 0)))
    if failed is None and codes.get("recorder", 0) != 0:
        failed, message = "recorder", f"recorder exited with code {codes['recorder']}"
    ok = failed is None and not interrupted
    if failed is not None:
        print(f"[run_ros] FAILED: {message}", file=sys.stderr)
    result = RosRunResult(run_dir, bag, 0 if ok else 1, wall, stop, interrupted or not ok, failed, message,
                          domain_id=lock.id,
                          cpu_s={n: round(cpu[p.pid], 3) for n, p in procs.items() if p.pid in cpu},
                          pids={n: p.pid for n, p in procs.items()}, last_tick=last_tick)
    if summarize and (bag / "metadata.yaml").exists():
        from scara_sim.summary import summarize as _summarize

        faults = [] if failed is None else [{"node": failed, "message": message}]
        result.summary = _summarize(run_dir, "ros", job_path, wall, params=params, robot_file=robot_path,
                                    pwm_mode=pwm_mode, interrupted=result.interrupted, faults=faults)
    return result
