"""Run the ROS 2 graph: recorder + main, axis, servo, plant as processes (no ros2 launch here).

:func:`run_ros` picks a free ROS domain (lock file per id), starts the recorder, then the
nodes (each in its own process group, log in ``out_dir/logs/``), shows progress in
simulated time from the recorder's progress file, and ends when the recorder holds every
expected message (:func:`expected_counts`, from the multirate schedule). Then it stops every
process by PID (SIGINT, SIGKILL after a grace period) and writes ``summary.json``
(:func:`scara_design.summary.summarize`, engine "ros"). No process is left behind
(``try/finally`` plus ``atexit``).

Failures (docs/ros.md, "Failures"): a node that exits stops the run within one poll plus the
stop grace, named in ``failed_node``/``message``; if it is the recorder, the bag is rebuilt
from its complete chunks (:func:`scara_record.bag.recover_bag`). A stalled lockstep (no message
recorded for ``stall_timeout_s`` once every node has started publishing) names the node the graph waits for
(:func:`stalled_node`, or a process found stopped). SIGINT/SIGTERM to the launcher stop the
run the same way (``stop_signal``); summary.json then says ``interrupted: true``.
"""

from __future__ import annotations

import atexit
import ctypes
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
from scara_common import records as c
from scara_common import schedule
from scara_common.graph import BLOCKS, DRIVE_GRAPH, DRIVE_REPLACES, GRAPH, link_delays
from scara_common.params import RobotParams, load_robot
from scara_common.timebase import tick_s
from scara_design.summary import summarize
from scara_engine.progress import Progress
from scara_main.controller import from_job_file
from scara_main.job import load_job_params
from scara_record.bag import recover_bag
from scara_ros.shm import remove_stale_segments

from scara_bringup import lifecycle
from scara_bringup.boundary import BOUNDARY_FILE, boundary_info

__all__ = ["RosRunResult", "RosRunError", "run_ros", "realtime_summary", "expected_counts",
           "stalled_node", "DomainLock", "stop_processes",
           "NODES", "STALL_TIMEOUT_S", "process_groups", "start_process"]

NODES = ("main", "axis", "servo", "plant")
MODULES = {"main": "scara_main.node", "axis": "scara_axis.node", "servo": "scara_servo.node",
           "plant": "scara_plant.node", "recorder": "scara_bringup.recorder"}
GRACE_S = 1.5          # SIGINT -> SIGKILL grace per stop stage (nodes, then the recorder)
POLL_S = 0.05
STALL_TIMEOUT_S = 5.0  # wall seconds without a recorded message (after the first /clock) = stalled
CONTROL_TOPICS = (c.TOPIC_SENSORS, c.TOPIC_ENCODER, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT,
                  c.TOPIC_PAYLOAD)
PIDS_FILE = "pids.json"  # {process: pid} of the run, written once every process is started
QUIET_S = 0.3          # all expected messages in: wait this long without new ones (fault diagnostics)


class RosRunError(RuntimeError):
    """The ROS graph failed (a node died, start-up failed, timeout)."""


@dataclass
class RosRunResult:
    """Outcome of :func:`run_ros`."""

    run_dir: Path
    bag: Path
    returncode: int                       # 0: complete; 1: a node died / timeout
    wall_time_s: float                    # launcher start to the last expected message recorded
    end_tick: int
    interrupted: bool
    failed_node: str | None = None
    message: str = ""
    summary: dict[str, Any] = field(default_factory=dict)
    domain_id: int = -1
    cpu_s: dict[str, float] = field(default_factory=dict)   # CPU time (user + system) per process
    pids: dict[str, int] = field(default_factory=dict)
    last_tick: int = -1                   # last /clock tick the recorder reported
    stop_signal: int | None = None        # SIGINT / SIGTERM that stopped the run
    recovered: bool = False               # the bag was rebuilt with recover_bag (recorder died)
    stop_latency_s: float = math.nan      # wall time from detecting a failure to every process gone
    ticking_wall_s: float = math.nan      # wall from the first /clock to the last message of the last tick (recorder)
    ticking_cpu_s: dict[str, float] = field(default_factory=dict)   # CPU per process from the first /clock on
    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)   # process name -> the nodes it hosts
    realtime: dict[str, Any] | None = None  # real time: the deadline statistics (:func:`realtime_summary`)


def expected_counts(stop_tick: int, end_tick: int, *, external_plant: bool = False,
                    external_drive: bool = False) -> dict[str, int]:
    """Messages per topic of a complete run that ends at ``stop_tick`` (plan end ``end_tick``).

    Every block runs at each tick of its grid in [0, stop_tick] (scara_common.schedule.expected_counts
    of the graph's declared schedules). External plant: the plant's topics are not counted.
    External drive: the graph main, axis and the drive boundary (scara_common.graph.DRIVE_GRAPH:
    the driver's encoder counts and /clock count, its optional topics do not).
    """
    if not 0 <= stop_tick <= end_tick:
        raise ValueError(f"stop_tick must be in [0, {end_tick}], got {stop_tick}")
    if external_plant and external_drive:
        raise ValueError("external_plant and external_drive exclude each other")
    if external_drive:
        return schedule.expected_counts(DRIVE_GRAPH, stop_tick)
    blocks = [s.block for s in GRAPH if not (external_plant and s.block == "plant")]
    out = schedule.expected_counts(GRAPH, stop_tick, blocks=blocks)
    if external_plant:   # the driver's own: its sensors count (the lockstep needs them), the rest is its affair
        out.pop(c.TOPIC_DIAGNOSTICS, None)
        out[c.TOPIC_SENSORS] = stop_tick // BLOCKS["plant"].output(c.TOPIC_SENSORS).period + 1
    return out


def stalled_node(last: dict[str, int], graph: Sequence[schedule.Schedule] = GRAPH) -> tuple[str, str]:
    """(node, reason): which node a stalled lockstep waits for, from the highest recorded tick per topic
    (scara_common.schedule.stalled_block of the graph's declared schedules; ``DRIVE_GRAPH`` with an
    external drive, whose block is named "drive")."""
    return schedule.stalled_block(graph, last)


def _proc_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) ``pid`` has used so far, from /proc; nan if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return math.nan
    fields = stat[stat.rfind(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")   # utime, stime (fields 14, 15)


def _proc_state(pid: int) -> str:
    """One-letter process state from /proc (``T`` stopped, ``t`` traced), "" if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    return stat[stat.rfind(")") + 2:][:1]


def _launcher_priority(priority: int, restore: tuple[int, int] | None = None) -> tuple[int, int] | None:
    """Real time: the launcher's thread on SCHED_FIFO above the nodes (it must always be able to stop
    them), ``priority`` 0 with ``restore``: back to what it was. Returns the policy to restore."""
    try:
        if restore is not None:
            os.sched_setscheduler(0, restore[0], os.sched_param(restore[1]))
            return None
        if not priority:
            return None
        old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        # the processes it starts must not inherit it (their start-up would run at real-time priority)
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
        return old
    except (OSError, AttributeError):
        return None


def _fifo(pid: int, priority: int) -> str:
    """Every thread of ``pid`` on SCHED_FIFO ``priority`` (real time: the recorder keeps up with the
    nodes, whose writers would otherwise block on its full history); what was applied."""
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        print(f"[run_ros] warning: the recorder runs without SCHED_FIFO {priority}: {exc}", file=sys.stderr)
        return f"normal ({exc})"
    return f"SCHED_FIFO {priority}"


class DomainLock:
    """Exclusive ROS_DOMAIN_ID: flock on ``/tmp/scara_ros_domains/<id>.lock`` (held while the object lives).

    A domain id is a machine-wide resource, so the directory is fixed (``/tmp``, whatever
    ``TMPDIR`` says; ``tempfile.gettempdir()`` only if ``/tmp`` is not writable). flock conflicts
    between any two opens, in one process (threads) or several, and dies with its holder.
    """

    LOW, HIGH = 20, 100   # Fast DDS ports stay below 65535 for ids up to 232; keep clear of 0
    DIR = Path("/tmp") / "scara_ros_domains"

    def __init__(self, domain_id: int | None = None) -> None:
        d = self.DIR
        try:
            d.mkdir(exist_ok=True)
        except OSError:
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


#: the hosts of the block nodes: the compiled runner (scara_bringup.compiled_host) or the Python faces
#: of the blocks (scara_ros.host, what ``ros2 run scara_servo scara_servo`` runs)
HOSTS = ("compiled", "python")


def _prctl() -> Any:
    """libc ``prctl`` (Linux), loaded in the launcher: a forked child must not import anything."""
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _prctl()
_PR_SET_PDEATHSIG = 1


def _die_with_launcher(launcher_pid: int) -> Any:
    """``preexec_fn`` of a node (and the recorder): SIGTERM to it when the launcher dies (``PR_SET_PDEATHSIG``).

    A launcher killed outright (SIGKILL, OOM: no ``finally``, no ``atexit``) releases its domain
    lock with its death; its nodes must not go on publishing in that domain, where the next run
    may start. SIGTERM is the nodes' clean stop (the recorder closes its bag).
    """
    def preexec() -> None:
        if _PRCTL is not None:
            _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != launcher_pid:   # it died before the prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


def start_process(group: tuple[str, ...], params_file: Path, env: dict[str, str], log: IO[bytes],
                  host: str = "compiled") -> subprocess.Popen:
    """Start the nodes of ``group`` in one process (scara_bringup.compose; with the Python host a single
    node runs its own module, as ``ros2 run``) in its own process group, parameters from ``params_file``; it
    gets SIGTERM if the launcher dies (:func:`_die_with_launcher`)."""
    if host not in HOSTS:
        raise ValueError(f"host must be one of {HOSTS}, got {host!r}")
    if host == "python" and len(group) == 1:
        mod = [MODULES[group[0]]]
    else:
        mod = ["scara_bringup.compose", *(["--python-host"] if host == "python" else []), *group]
    cmd = [sys.executable, "-m", *mod, "--ros-args", "--params-file", str(params_file)]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=_die_with_launcher(os.getpid()))


def process_groups(compose: Sequence[Sequence[str]] = (), *, external_plant: bool = False,
                   external_drive: bool = False) -> dict[str, tuple[str, ...]]:
    """Process name -> the blocks it hosts: every composed group as one process (named by its nodes,
    ``"servo+plant"``), every other node alone; without the plant when a driver stands in for it,
    without the servo and the plant when a drive does (scara_common.graph.DRIVE_REPLACES)."""
    groups: list[tuple[str, ...]] = []
    taken: set[str] = set()
    if external_drive:
        if external_plant:
            raise ValueError("--external-plant and --external-drive exclude each other")
        inside = sorted({n for g in compose for n in g} & set(DRIVE_REPLACES))
        if inside:
            raise ValueError(f"compose: {inside} external (--external-drive replaces {' and '.join(DRIVE_REPLACES)})")
        taken = set(DRIVE_REPLACES)   # not started here
    for g in compose:
        blocks = tuple(n for n in NODES if n in set(g))
        unknown = set(g) - set(NODES)
        if unknown or not blocks:
            raise ValueError(f"compose: unknown node {sorted(unknown) or list(g)} (nodes: {', '.join(NODES)})")
        if taken & set(blocks):
            raise ValueError(f"compose: {sorted(taken & set(blocks))} in two groups")
        if external_plant and "plant" in blocks:
            raise ValueError("compose: the plant is external (--external-plant)")
        taken |= set(blocks)
        groups.append(blocks)
    for n in NODES:
        if n not in taken and not (external_plant and n == "plant"):
            groups.append((n,))
    return {"+".join(g): g for g in groups}


def _params_file(path: Path, group: tuple[str, ...], params: Mapping[str, Mapping[str, Any]]) -> Path:
    """A ROS 2 params file with one section per node of ``group``."""
    doc = {f"/{BLOCKS[b].node}": {"ros__parameters": dict(params[b])} for b in group}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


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
                p.send_signal(signal.SIGCONT)   # a stopped (stalled) process must run to handle SIGINT
                p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace_s
    while not all(_reap(p, cpu) for p in procs.values()) and time.monotonic() < deadline:
        time.sleep(0.02)
    for p in procs.values():
        if not _reap(p, cpu):
            p.kill()
            t_end = time.monotonic() + 5.0
            while not _reap(p, cpu) and time.monotonic() < t_end:   # reaped with its CPU time, like the others
                time.sleep(0.005)
            if p.returncode is None:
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


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def _recover(bag: Path) -> bool:
    """Rebuild ``bag`` from its complete chunks (its writer died); the unclosed one is removed."""
    if not bag.exists() or (bag / "metadata.yaml").exists():
        return False
    broken = bag.with_name(bag.name + ".unclosed")
    bag.rename(broken)
    try:
        recover_bag(broken, bag)
    except Exception as exc:  # noqa: BLE001 - keep the raw file for a manual `mcap recover`
        print(f"[run_ros] bag recovery failed: {exc}; the unclosed bag is {broken}", file=sys.stderr)
        return False
    for f in broken.iterdir():
        f.unlink()
    broken.rmdir()
    return True


def _remove_stale_segments(when: str) -> None:
    """The Fast DDS segments dead processes left in /dev/shm (a killed node's; scara_ros.shm), said on stderr."""
    n, freed = remove_stale_segments()
    if n:
        print(f"[run_ros] {when}: removed {n} Fast DDS shared-memory segments of dead processes "
              f"({freed / 2**20:.0f} MB)", file=sys.stderr, flush=True)


def run_ros(job_path: str | Path, robot_path: str | Path | None, out_dir: str | Path, pwm_mode: str = "switched",
            external_plant: bool = False, progress: bool = True, timeout_s: float | None = None, *,
            stop_tick: int | None = None, domain_id: int | None = None, summarize: bool = True,
            stall_timeout_s: float = STALL_TIMEOUT_S, handle_signals: bool = True,
            tick_stats: bool = False, node_params: Mapping[str, Mapping[str, Any]] | None = None,
            compose: Sequence[Sequence[str]] = (), host: str = "compiled",
            delays: Mapping[str, int] | None = None, realtime: bool = False, rtf: float = 1.0,
            realtime_priority: int = 0, external_drive: bool = False) -> RosRunResult:
    """Run ``job_path`` on the ROS graph into ``out_dir`` (``bag/``, ``logs/``, ``summary.json``).

    ``timeout_s`` (wall): default 60 s + 20x the simulated length. ``stop_tick``: end earlier
    than the plan (tests). ``external_plant``: start everything but the plant and wait for a
    driver on the contract topics (docs/ros.md). ``compose``: groups of nodes to run each in one
    process (``[("servo", "plant")]``; scara_bringup.compose), a failure is then named by the
    group (``"servo+plant"``). ``stall_timeout_s``: wall time without a new recorded message, once
    every node is past its start-up gate (a message on each control-path topic), after which the
    lockstep counts as stalled. ``handle_signals`` (main thread only): SIGINT/SIGTERM stop the run
    cleanly (``stop_signal``). ``tick_stats``: every process writes ``out_dir/tickstats/<process>.json``
    at shutdown (``scara_ros.tickstats``, wall time per phase). ``node_params``: extra node
    parameters, ``{node: {name: value}}`` (e.g. ``{"servo": {"watchdog_timeout_s": 1.0}}``).
    ``host``: "compiled" (the block kernels run by the compiled runner, scara_bringup.compiled_host)
    or "python" (the blocks' Python faces, scara_ros.host, as ``ros2 run`` starts each node).
    ``delays``: link delays in ticks (``{"plant.pwm": 2}``, scara_common.graph.link_delays), set as
    the receiving nodes' ``link_delay_ticks.<input>`` parameters. ``realtime``: against the wall
    clock at ``rtf`` (docs/ros.md, "Real time"; compiled host only): the process hosting the plant
    keeps time, late commands are deadline misses (``summary["realtime"]``); a node whose primary
    topic falls ``stall_timeout_s`` of wall time behind /clock is named as stopped;
    ``realtime_priority``: the node processes' SCHED_FIFO priority once they tick (default 0: the
    normal scheduler; the recorder then runs one below, the launcher one above).
    ``external_drive``: start main and axis only and wait for a hardware drive on the drive boundary
    (scara_common.graph.DRIVE; docs/interfaces.md). Either external mode: pass the driver's
    ``domain_id``; every run prints the ROS domain it took and writes ``out_dir/boundary.json``
    (scara_bringup.boundary).
    Returns :class:`RosRunResult`; never raises for a node failure (``returncode`` 1,
    ``failed_node``).
    """
    job_path = Path(job_path)
    params: RobotParams = load_robot(robot_path) if robot_path is not None else load_job_params(job_path)
    end_tick = from_job_file(job_path, params)[2].end_tick
    stop = end_tick if stop_tick is None else int(stop_tick)
    expected = expected_counts(stop, end_tick, external_plant=external_plant, external_drive=external_drive)
    if realtime and host != "compiled":
        raise ValueError("realtime: the compiled host only (the Python host runs in lockstep)")
    if not (math.isfinite(rtf) and 0 < rtf <= 100):
        raise ValueError(f"rtf must be a finite number in (0, 100], got {rtf}")
    timeout = 60.0 + (max(20.0, 2.0 / rtf) if realtime else 20.0) * tick_s(stop) if timeout_s is None \
        else float(timeout_s)
    if not stall_timeout_s > 0:
        raise ValueError(f"stall_timeout_s must be > 0, got {stall_timeout_s}")
    groups = process_groups(compose, external_plant=external_plant, external_drive=external_drive)
    run = _Run(Path(out_dir), groups, tick_stats, domain_id, host)
    run.graph = DRIVE_GRAPH if external_drive else GRAPH
    _announce(run, boundary_info(job_path, robot_path, stop_tick=stop, params=params))
    run.realtime_rtf = rtf if realtime else None
    run.recorder_priority = max(0, int(realtime_priority) - 1) if realtime else 0
    rt = {"realtime": True, "rtf": float(rtf), "realtime_stats_dir": str(run.realtime_dir.resolve()),
          "realtime_priority": int(realtime_priority)} if realtime else None
    run.prepare(_node_parameters(job_path, robot_path, stop, pwm_mode, node_params, link_delays(delays), rt))
    _remove_stale_segments("before the run")
    bar = Progress(tick_s(stop), label="ros", enabled=progress)
    sched = _launcher_priority(int(realtime_priority) + 1 if realtime and realtime_priority else 0)
    try:
        with _signals(handle_signals) as got_signal:
            run.start(got_signal)
            run.poll(expected, timeout, stall_timeout_s, got_signal, bar)
    finally:
        run.stop()
        _launcher_priority(0, sched)
        bar.close(tick_s(max(run.last_tick, 0)))
        _remove_stale_segments("after the run")
    result = run.result(stop)
    if realtime:
        result.realtime = realtime_summary(run.realtime_dir, rtf, result)
    if summarize and (run.bag / "metadata.yaml").exists():
        result.summary = _summary(result, run, job_path, params, robot_path, pwm_mode)
    return result


def _announce(run: _Run, info: dict[str, Any]) -> None:
    """Tell an external driver where the graph runs: the ROS domain on stderr, and
    ``RUN_DIR/boundary.json`` (scara_bringup.boundary plus ``ros_domain_id``, ``discovery_range``)."""
    env = run.env
    info = {**info, "ros_domain_id": run.lock.id, "discovery_range": env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}
    (run.run_dir / BOUNDARY_FILE).write_text(json.dumps(info, indent=2) + "\n")
    print(f"[run_ros] ROS_DOMAIN_ID={run.lock.id} ROS_AUTOMATIC_DISCOVERY_RANGE={info['discovery_range']} "
          f"(driver facts: {run.run_dir / BOUNDARY_FILE})", file=sys.stderr)


def _node_parameters(job: Path, robot: str | Path | None, stop: int, pwm_mode: str,
                     extra: Mapping[str, Mapping[str, Any]] | None, delays: Mapping[str, int] | None = None,
                     realtime: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """The parameters of every node of the run (docs/ros.md): ``realtime`` (every node's real-time
    parameters), the link delays as the receiving nodes' ``link_delay_ticks.<input>``, then ``extra``
    merged in."""
    common: dict[str, Any] = {"record": True, "autostart": False, **(realtime or {})}   # the bring-up: lifecycle
    if robot is not None:
        common["robot_file"] = str(Path(robot).resolve())
    j = str(job.resolve())
    out = {"main": {**common, "job": j, "stop_tick": stop}, "axis": {**common, "job": j},
           "servo": dict(common), "plant": {**common, "job": j, "pwm_mode": pwm_mode, "stop_tick": stop}}
    for key, d in (delays or {}).items():
        block, name = key.split(".", 1)
        out[block][f"link_delay_ticks.{name}"] = int(d)
    for name, more in (extra or {}).items():
        if name not in out:
            raise ValueError(f"node_params: unknown node {name!r} (one of {sorted(out)})")
        out[name].update(more)
    return out


class _signals:
    """SIGINT/SIGTERM to the launcher, recorded (main thread only): ``with _signals(on) as got:``."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.got: dict[str, int | None] = {"sig": None}
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> dict[str, int | None]:
        if self.enabled:
            try:
                for sig in (signal.SIGINT, signal.SIGTERM):
                    self._previous[sig] = signal.signal(sig, self._on)
            except ValueError:   # not the main thread
                self._previous = {}
        return self.got

    def _on(self, signum: int, frame: Any) -> None:  # noqa: ARG001
        self.got["sig"] = self.got["sig"] or signum

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class _Run:
    """One ROS run's processes and what the poll learnt (the phases of :func:`run_ros`)."""

    def __init__(self, run_dir: Path, groups: dict[str, tuple[str, ...]], tick_stats: bool,
                 domain_id: int | None, host: str = "compiled") -> None:
        self.host = host
        self.run_dir = run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        self.bag = run_dir / "bag"
        if self.bag.exists():
            raise RosRunError(f"{self.bag} already exists")
        self.logs = run_dir / "logs"
        self.logs.mkdir(exist_ok=True)
        self.realtime_dir = run_dir / "realtime"      # the processes' deadline statistics (real time)
        self.realtime_rtf: float | None = None
        self.recorder_priority = 0    # real time: the recorder's SCHED_FIFO priority (below the nodes')
        self.progress_file = run_dir / "recorder_progress.json"
        self.progress_file.unlink(missing_ok=True)
        self.groups = groups
        self.graph: Sequence[schedule.Schedule] = GRAPH   # the declared graph of the run (stall diagnosis)
        self.lock = DomainLock(domain_id)
        self.env = ros_env(self.lock.id)
        if tick_stats:
            self.env["SCARA_TICK_STATS"] = str((run_dir / "tickstats").resolve())   # scara_ros.tickstats.ENV
        self.procs: dict[str, subprocess.Popen] = {}
        self.bringup: lifecycle.Bringup | None = None     # configures, then activates every node
        self.files: list[IO[bytes]] = []
        self.cpu: dict[int, float] = {}
        self.codes: dict[str, int] = {}
        self.failed: str | None = None
        self.message, self.kind, self.interrupted = "", "", False
        self.t0 = time.perf_counter()
        self.t_fail = math.nan
        self.t_complete: float | None = None
        self.t_first_clock: float | None = None
        self.cpu_at_clock: dict[int, float] = {}
        self.last_tick = -1
        self.stop_signal: int | None = None
        self._atexit = lambda: stop_processes(self.procs, 1.0)
        atexit.register(self._atexit)

    def prepare(self, params: dict[str, dict[str, Any]]) -> None:
        self.param_files = {name: _params_file(self.logs / f"params_{name}.yaml", g, params)
                            for name, g in self.groups.items()}

    def _launch(self, name: str, start: Any) -> None:
        f = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115 (closed in stop)
        self.files.append(f)
        self.procs[name] = start(f)

    def start(self, got_signal: dict[str, int | None]) -> None:
        """The recorder, then (once it records) every node process; pids.json lists them."""
        self._launch("recorder", lambda f: subprocess.Popen(
            [sys.executable, "-m", MODULES["recorder"], "--ros-args", *_p("out", self.bag.resolve()),
             *_p("progress_file", self.progress_file.resolve())],
            env=self.env, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
            preexec_fn=_die_with_launcher(os.getpid())))
        deadline = time.monotonic() + 30.0
        while _read_progress(self.progress_file) is None and got_signal["sig"] is None:
            if self.procs["recorder"].poll() is not None or time.monotonic() > deadline:
                raise RosRunError("the recorder did not start (see logs/recorder.log)")
            time.sleep(POLL_S)
        if self.recorder_priority:
            _fifo(self.procs["recorder"].pid, self.recorder_priority)
        if got_signal["sig"] is None:
            for name, group in self.groups.items():
                self._launch(name, lambda f, g=group, n=name: start_process(g, self.param_files[n], self.env, f,
                                                                             self.host))
            f = open(self.logs / "lifecycle.log", "wb")  # noqa: SIM115 (closed in stop)
            self.files.append(f)
            self.bringup = lifecycle.Bringup([BLOCKS[b].node for g in self.groups.values() for b in g], self.env,
                                             self.logs / "lifecycle.json", f, _die_with_launcher(os.getpid()))
        (self.run_dir / PIDS_FILE).write_text(json.dumps({n: p.pid for n, p in self.procs.items()}) + "\n")

    def _dead(self) -> str | None:
        dead = [n for n, p in self.procs.items() if _reap(p, self.cpu)]
        return dead[0] if dead else None

    def _fail(self, who: str | None, kind: str, message: str) -> None:
        self.t_fail = time.perf_counter()
        self.failed, self.kind, self.message = who, kind, message

    def poll(self, expected: dict[str, int], timeout: float, stall_timeout_s: float,
             got_signal: dict[str, int | None], bar: Progress) -> None:
        """Until every expected message is recorded (and nothing more comes), a process dies, the
        lockstep stalls, the timeout passes or a signal arrives."""
        deadline = time.monotonic() + timeout
        total, t_change, t_done = -1, time.monotonic(), None
        control = [t for t in CONTROL_TOPICS if t in expected]   # the start-up gate of this graph
        while True:
            now = time.monotonic()
            if got_signal["sig"] is not None:
                self.stop_signal = got_signal["sig"]
                self.interrupted, self.kind = True, "interrupted"
                self.message = f"interrupted by {signal.Signals(self.stop_signal).name}"
                return
            if self.bringup is not None and self._bringup_failed():
                return
            dead = self._dead()
            if dead is not None:
                exited = f"node {dead} {_exit_text(self.procs[dead].returncode)} during the run (see " \
                         f"{self.logs / (dead + '.log')})"
                stopped = self._stopped()
                if stopped:   # the stopped process is the cause, not the one that gave up on it
                    self._fail(stopped[0], "stalled", f"lockstep stalled: node {stopped[0]}: its process is stopped "
                               f"(SIGSTOP); then {exited}")
                else:
                    self._fail(dead, "node_exited", exited)
                return
            held = self._stopped_longer_than(stall_timeout_s, now)
            if held is not None:   # stopped, even while the others run on without it (e.g. the axis)
                self._fail(held, "stalled", f"lockstep stalled at simulated tick {self.last_tick}: node {held}: its "
                           f"process is stopped (SIGSTOP, state T in /proc/{self.procs[held].pid}/stat) for more "
                           f"than {stall_timeout_s:g} s")
                return
            prog = _read_progress(self.progress_file)
            if prog is not None:
                self.last_tick = max(self.last_tick, int(prog.get("clock_tick", -1)))
                if self.last_tick >= 0 and self.t_first_clock is None:
                    self.t_first_clock = time.perf_counter()
                    self.cpu_at_clock = {p.pid: _proc_cpu_s(p.pid) for p in self.procs.values()}
                bar.update(tick_s(max(self.last_tick, 0)))
                counts = prog.get("counts", {})
                n = sum(counts.values())
                if n != total:
                    total, t_change = n, now
                if all(counts.get(k, 0) >= v for k, v in expected.items()):
                    if t_done is None:
                        self.t_complete = time.perf_counter()
                    t_done = now if t_done is None or t_change > t_done else t_done
                    if now - t_done >= QUIET_S:   # every expected message in, and nothing more coming
                        return
                elif all(counts.get(k, 0) > 0 for k in control) and now - t_change > stall_timeout_s:
                    self._stalled(prog, stall_timeout_s)
                    return
                elif self.realtime_rtf is not None and self._lagging(prog, stall_timeout_s):
                    return
            if now > deadline:
                self.interrupted, self.kind = True, "timeout"
                self.message = f"timeout after {timeout:.0f} s at simulated tick {self.last_tick}"
                return
            time.sleep(POLL_S)

    def _bringup_failed(self) -> bool:
        """The managed bring-up (scara_bringup.lifecycle) failed: fail naming the node and the reason."""
        f = self.bringup.failure()
        if f is None:
            return False
        block = f["node"].removeprefix("scara_")
        who = self._process_of(block) if block else None
        why = lifecycle.last_error(self.logs / f"{who}.log") if who else ""
        self._fail(who, "lifecycle", f"node {who}: {f['transition']} failed ({f['reason']})"
                   + (f": {why}" if why else "") + f" (see {self.logs / 'lifecycle.json'})")
        return True

    def _process_of(self, block: str) -> str:
        return next((n for n, g in self.groups.items() if block in g), block)

    def _stopped_longer_than(self, limit_s: float, now: float) -> str | None:
        """The first process found stopped in every poll for more than ``limit_s`` (wall), else None."""
        since = self.__dict__.setdefault("_t_stopped", {})
        stopped = set(self._stopped())
        for name in list(since):
            if name not in stopped:
                del since[name]
        for name in stopped:
            since.setdefault(name, now)
        late = [n for n, t in since.items() if now - t > limit_s]
        return min(late, key=since.__getitem__) if late else None

    def _stopped(self) -> list[str]:
        """The processes found stopped (state ``T``/``t`` in /proc/<pid>/stat)."""
        return [name for name, p in self.procs.items() if _proc_state(p.pid) in ("T", "t")]

    def _stalled(self, prog: dict[str, Any], stall_timeout_s: float) -> None:
        stopped = self._stopped()
        if stopped:
            who, why = stopped[0], "its process is stopped (SIGSTOP)"
        else:
            block, why = stalled_node(prog.get("last", {}), self.graph)
            who = self._process_of(block)
        self._fail(who, "stalled", f"lockstep stalled: no message for {stall_timeout_s:g} s at simulated tick "
                   f"{self.last_tick}; waiting for node {who}: {why}")

    def _lagging(self, prog: dict[str, Any], stall_timeout_s: float) -> bool:
        """Real time: a node whose primary topic is ``stall_timeout_s`` of wall time behind /clock
        stopped working (the time master runs on without it); fail naming it (or a stopped process)."""
        last = prog.get("last", {})
        clock = last.get(c.TOPIC_CLOCK, -1)
        lag = round(stall_timeout_s * self.realtime_rtf / tick_s(1))
        for s in GRAPH:
            if self._process_of(s.block) not in self.procs or s.primary not in last:
                continue
            if clock - last[s.primary] > lag:
                who = self._process_of(s.block)
                stopped = [n for n, p in self.procs.items() if _proc_state(p.pid) in ("T", "t")]
                why = "its process is stopped (SIGSTOP)" if who in stopped else \
                    f"its {s.primary} stopped at tick {last[s.primary]}"
                self._fail(who, "lagging", f"real time: node {who} fell {stall_timeout_s:g} s behind the time "
                           f"master at simulated tick {clock}: {why}")
                return True
        return False

    def _ticking_wall(self) -> float:
        """Wall s from the first /clock to the last message of the last tick, as the recorder saw them
        (its progress file; CLOCK_MONOTONIC), else from the launcher's 50 ms polls; nan if incomplete."""
        if self.t_complete is None or self.t_first_clock is None:
            return math.nan
        wall = (_read_progress(self.progress_file) or {}).get("wall") or {}
        a, b = wall.get("first_clock"), wall.get("last_tick")
        if isinstance(a, float) and isinstance(b, float) and b >= a:
            return b - a
        return self.t_complete - self.t_first_clock

    def stop(self) -> None:
        """Every node process, then the recorder (SIGINT, SIGKILL after the grace); files, lock."""
        self.wall = (self.t_complete if self.t_complete is not None and self.failed is None and not self.interrupted
                     else time.perf_counter()) - self.t0
        if self.bringup is not None:
            self.bringup.stop()
        rec = self.procs.pop("recorder", None)
        self.codes = stop_processes(self.procs, cpu=self.cpu)
        if rec is not None:
            self.codes["recorder"] = stop_processes({"recorder": rec}, GRACE_S, cpu=self.cpu)["recorder"]
            self.procs["recorder"] = rec
        self.stop_latency = time.perf_counter() - self.t_fail
        atexit.unregister(self._atexit)
        for f in self.files:
            f.close()
        self.lock.release()

    def result(self, stop: int) -> RosRunResult:
        """The outcome, after a recorder that died in the teardown is judged and its bag recovered."""
        code = self.codes.get("recorder", 0)
        if self.failed is None and not self.interrupted and code != 0:
            if (self.bag / "metadata.yaml").is_file() and (_read_progress(self.progress_file) or {}).get("closed"):
                # the bag was closed completely (metadata.yaml is its last write), then the process
                # died in the ROS teardown: nothing is lost, say so and go on
                print(f"[run_ros] warning: recorder {_exit_text(code)} after closing the bag (in the ROS "
                      "teardown); the bag is complete", file=sys.stderr)
            else:
                self.failed, self.kind = "recorder", "node_exited"
                self.message = f"recorder {_exit_text(code)} while closing the bag"
        recovered = _recover(self.bag)
        if recovered:
            self.message += "; bag recovered from its complete chunks (scara_record.bag.recover_bag)"
        ok = self.failed is None and not self.interrupted
        if self.failed is not None:
            took = f" (every process stopped {self.stop_latency:.2f} s later)" if math.isfinite(self.stop_latency) \
                else ""
            print(f"[run_ros] FAILED: {self.message}{took}", file=sys.stderr)
        elif self.interrupted:
            print(f"[run_ros] {self.message}", file=sys.stderr)
        procs = self.procs
        return RosRunResult(
            self.run_dir, self.bag, 0 if ok else 1, self.wall, stop, not ok, self.failed, self.message,
            domain_id=self.lock.id, cpu_s={n: round(self.cpu[p.pid], 3) for n, p in procs.items() if p.pid in self.cpu},
            pids={n: p.pid for n, p in procs.items()}, last_tick=self.last_tick, stop_signal=self.stop_signal,
            recovered=recovered, stop_latency_s=self.stop_latency, groups=dict(self.groups),
            ticking_wall_s=self._ticking_wall(),
            ticking_cpu_s={n: round(self.cpu[p.pid] - self.cpu_at_clock[p.pid], 3) for n, p in procs.items()
                           if p.pid in self.cpu and math.isfinite(self.cpu_at_clock.get(p.pid, math.nan))})


def _summary(result: RosRunResult, run: _Run, job_path: Path, params: RobotParams, robot_path: str | Path | None,
             pwm_mode: str) -> dict[str, Any]:
    faults = []
    if run.failed is not None or run.kind == "timeout":
        tick = max(run.last_tick, 0)
        faults = [{"tick": tick, "time_s": tick_s(tick), "unit": run.failed or "launcher", "axis": None,
                   "kind": run.kind, "values": {}, "message": run.message}]
    extra: dict[str, Any] = {"failure": {"node": run.failed, "kind": run.kind, "message": run.message}} \
        if run.kind else {}
    if result.realtime is not None:
        extra["realtime"] = result.realtime
    return summarize(run.run_dir, "ros", job_path, result.wall_time_s, params=params, robot_file=robot_path,
                     pwm_mode=pwm_mode, interrupted=result.interrupted, faults=faults, extra=extra or None)


def realtime_summary(stats_dir: Path, rtf: float, result: RosRunResult) -> dict[str, Any]:
    """summary.json ``realtime``: the requested and achieved RTF (the master's clock, and simulated over
    the recorder's ticking wall), the master's overruns, every link of every process (misses, worst
    lateness, slack percentiles and histogram) and the totals (``miss_ratio`` = missed / due)."""
    procs = {}
    for f in sorted(stats_dir.glob("*.json")):
        try:
            procs[f.stem] = json.loads(f.read_text())
        except (OSError, ValueError) as exc:
            procs[f.stem] = {"error": f"unreadable: {exc}"}
    links = {name: link for d in procs.values() for name, link in (d.get("links") or {}).items()}
    master = next((d for d in procs.values() if d.get("master")), None)
    clock = (master or {}).get("clock") or {}
    due = sum(x["due"] for x in links.values())
    misses = sum(x["misses"] for x in links.values())
    sim = tick_s(result.end_tick)
    wall = result.ticking_wall_s
    return {"rtf_requested": rtf, "rtf_achieved": clock.get("rtf_achieved"),
            "rtf_recorded": round(sim / wall, 5) if math.isfinite(wall) and wall > 0 else None,
            "master": None if master is None else master.get("process"),
            "overruns": clock.get("overruns"), "worst_overrun_us": clock.get("worst_overrun_us"),
            "due": due, "misses": misses, "miss_ratio": misses / due if due else 0.0,
            "worst_lateness_us": max((x["worst_lateness_us"] for x in links.values()), default=0.0),
            "links": links, "processes": sorted(procs),
            "scheduling": {n: d.get("scheduling") for n, d in procs.items()}}
