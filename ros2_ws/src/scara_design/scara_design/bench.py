"""Benchmark of both engines and the cores: ``scripts/bench [--quick] [--out FILE] [--profile]``.

Measures in one run, prints a table and writes JSON (default ``runs/bench.json``; keys below,
numbers in docs/performance.md). RTF = simulated s / wall s.

=========================================== ===================================================================
``inprocess_switched_rtf``                  in-process engine on the default job (fig8), switched PWM (17 FTIs),
                                            bag written; wall = ``RunResult.wall_time_s`` (tick loop + bag close)
``inprocess_averaged_rtf``                  the same with averaged PWM; both the median of REPEATS = 3 runs
                                            (both: the compiled engine ``compiled.run_compiled``, byte-identical bags;
                                            ``inprocess_reference_*_rtf``: the Python cores, ``run_inprocess``)
``inprocess_averaged_observe_rtf``          the compiled engine, averaged PWM, recording only a sweep run's topics
                                            (``scara_design.sweep.OBSERVE_TOPICS``: no 5 kHz topic); median of 3
``ros_switched_rtf``                        the same job on the ROS graph (``launcher.run_ros``), wall from first
                                            tick to last (``RosRunResult.ticking_wall_s``, ``ros_timing_method``)
``ros_floor_rtf``                           0.2 ms / (2 x ``ros_hop_latency_us`` median + the compiled cores' time
                                            per tick, ``inprocess_switched.kernel_us_per_tick``): what two hops per
                                            tick allow; ``ros_floor_ratio`` = ``ros_switched_rtf`` / it
``ros_composed_drive_rtf``                  the ROS graph with servo and plant in one process (main, axis separate)
``ros_composed_all_rtf``                    all four nodes in one process (the recorder separate); both the
                                            median of REPEATS runs, the layouts taking turns (``ros_composed_*.runs``)
``ros_cpu_us_per_tick``                     CPU time (user + system, from the reaped children) per tick per process
``ros_startup_s``                           wall of the stop_tick 0 run: recorder and nodes up, tick 0 recorded
``ros_hop_latency_us``                      {median, p99}: half the round trip of a 4-axis JointState between two
                                            processes, CONTROL QoS, ``WaitSetLoop`` (scara_ros.bench_hop), with
                                            3 extra idle subscribers (the readers of /scara/sensors)
``plant_period_us``                         one ``Plant.advance`` of a 17-FTI schedule (validation + numba kernel)
``reference_numpy_rtf``                     plant alone, numpy reference (scara_plant.model), same schedules
``sweep_speedup``                           wall(8-run sweep, 1 worker) / wall(same sweep, 2 workers): the shipped
                                            ``sweeps/bench.yaml`` (Fig. 8 move, averaged PWM; --quick: a 2 deg move)
``sweep_runs_per_min``                      8 runs x 60 / wall of that sweep on 2 workers (``run_sweep``: the pool,
                                            the runs, their summaries and metrics, the CSV and the plots)
``cost_per_sim_s_ratio_long_vs_short``      wall per simulated s of a 4x longer job (21 fig8 moves, 19.5 s simulated)
                                            / that of the short job (5 moves); compiled engine, bag written; the
                                            least disturbed (min) of 3 interleaved child runs of each
``peak_rss_mb``                             {"inprocess": MB of the child process that ran the long job,
                                            "ros": {node: VmHWM MB}} (ROS: /proc of the launcher's children)
``realtime_*``                              the graph against the wall clock (scara_design.bench_realtime)
``machine``                                 cores, CPU model, Python, numpy, numba, rclpy, rosbags versions
=========================================== ===================================================================

The ROS measurements run in child processes (``python -m scara_bringup.bench_ros``; this module
reads back their JSON results and imports no ROS). ``--quick`` shortens every run (tests);
``--profile`` adds a cProfile table of the in-process tick loop grouped by core (plant, servo, axis,
main, wire encoding, CDR, bag writing) and a ROS table (``ros.profile``: :func:`ros_profile` of a
second, instrumented ROS run, ``scara_ros.tickstats``): per node the median us per tick of wait /
take / decode / step / convert / publish / write, its CPU, and the critical path
(plant -> servo -> plant hops and turns, the axis tick every 8).
"""

from __future__ import annotations

import cProfile
import dataclasses
import importlib.metadata
import json
import math
import os
import platform
import pstats
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from scara_common import inputfile
from scara_common import records as c
from scara_common.params import load_robot
from scara_engine.compiled import run_compiled
from scara_engine.inprocess import build_cores, run_cores, run_inprocess
from scara_main import jobs_dir
from scara_main.controller import from_job_file
from scara_plant.plant import Plant
from scara_record.bag import BagWriter
from scara_servo.pwm import PwmGenerator

from scara_design import bench_realtime
from scara_design.sweep import OBSERVE_TOPICS, load_spec, run_sweep

__all__ = ["KEYS", "run_bench", "profile_table", "ros_profile", "print_ros_profile", "main"]

KEYS = (
    "inprocess_switched_rtf",
    "inprocess_averaged_rtf",
    "inprocess_averaged_observe_rtf",
    "inprocess_reference_switched_rtf",
    "inprocess_reference_averaged_rtf",
    "ros_switched_rtf",
    "ros_floor_rtf",
    "ros_floor_ratio",
    "ros_composed_drive_rtf",
    "ros_composed_all_rtf",
    "ros_cpu_us_per_tick",
    "ros_startup_s",
    "ros_hop_latency_us",
    "plant_period_us",
    "reference_numpy_rtf",
    "sweep_speedup",
    "sweep_runs_per_min",
    "cost_per_sim_s_ratio_long_vs_short",
    "peak_rss_mb",
    *bench_realtime.KEYS,
    "machine",
)

DEFAULT_JOB = jobs_dir() / "fig8.yaml"
#: the shipped 8-run sweep of sweep_speedup and sweep_runs_per_min
BENCH_SWEEP = Path(__file__).resolve().parents[4] / "sweeps" / "bench.yaml"
TICK_S = 2e-4

# Fig. 8 move there and back twice (4 motions): about 4x the simulated length of fig8.yaml
_LONG_JOB = """job: bench_long
robot: null
points:
  home: {joints: [0.0, 0.0, 0.0, 0.0]}
  a100: {joints: [100.0, 0.0, 0.0, 0.0]}
start: home
motions:
  - {type: ptp, to: a100, speed: 90, accel: 100, payload: 0.0}
  - {type: ptp, to: home, speed: 90, accel: 100, payload: 0.0}
  - {type: ptp, to: a100, speed: 90, accel: 100, payload: 0.0}
  - {type: ptp, to: home, speed: 90, accel: 100, payload: 0.0}
  - {type: ptp, to: a100, speed: 90, accel: 100, payload: 0.0}
settle: 0.3
"""
#: runs per in-process RTF and per job of the cost ratio (the median is reported)
REPEATS = 3
_SHORT_SWEEP_JOB = """job: bench_sweep
robot: null
points:
  home: {joints: [0.0, 0.0, 0.0, 0.0]}
  tgt: {joints: [{deg}, 0.0, 0.0, 0.0]}
start: home
motions:
  - {type: ptp, to: tgt, speed: 90, accel: 100, payload: 0.0}
settle: {settle}
"""


# --------------------------------------------------------------------------- helpers


def _machine() -> dict[str, Any]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    out: dict[str, Any] = {"cores": os.cpu_count(), "cpu_model": model or platform.processor(),
                           "python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("numpy", "numba", "rclpy", "rosbags"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = None
    try:
        out["load_avg_1min"] = os.getloadavg()[0]
    except OSError:
        pass
    return out


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[4] / ".cache" / "numba"))
    return env


def _run_child(job: Path, out: Path, mode: str, end_tick: int | None) -> dict[str, Any]:
    """Run the in-process engine in a child process; its timings plus its peak RSS (wait4)."""
    cmd = [sys.executable, "-m", "scara_design.bench", "--child", str(job), str(out), mode,
           str(-1 if end_tick is None else end_tick)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, env=_child_env())
    assert p.stdout is not None
    data = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"bench child failed ({p.returncode}): {' '.join(cmd)}")
    res = json.loads(data.decode().strip().splitlines()[-1])
    res["peak_rss_mb"] = ru.ru_maxrss / 1024.0   # Linux: KiB
    return res


def _child_main(job: str, out: str, mode: str, end_tick: int) -> int:
    # load the numba kernels first (~0.3 s each from the cache) so the timed run is steady state
    run_compiled(job, out_dir=Path(out) / "warm", mode=mode, progress=False, end_tick=10)
    r = run_compiled(job, out_dir=Path(out) / "run", mode=mode, progress=False,
                 end_tick=None if end_tick < 0 else end_tick)
    print(json.dumps({"sim_s": r.last_tick * TICK_S, "wall_s": r.wall_time_s, "ticks": r.last_tick}))
    return 0


def _inprocess_rtf(job: Path, out: Path, mode: str, end_tick: int | None, impl: str = "fast",
                   topics: Any = None) -> dict[str, Any]:
    """RTF of the compiled engine (``impl="fast"``, scara_engine.compiled; ``topics``: the recorded
    subset) or the core composition."""
    t0 = time.perf_counter()
    if impl == "fast":
        r = run_compiled(str(job), out_dir=out, mode=mode, progress=False, end_tick=end_tick, topics=topics)
    else:
        r = run_inprocess(str(job), out_dir=out, mode=mode, progress=False, end_tick=end_tick)
    total = time.perf_counter() - t0
    sim = r.last_tick * TICK_S
    out = {"rtf": sim / r.wall_time_s, "sim_s": sim, "wall_s": r.wall_time_s, "total_wall_s": total,
           "us_per_tick": r.wall_time_s / max(r.last_tick, 1) * 1e6}
    kernel = getattr(r, "timings", {}).get("kernel")
    if kernel is not None:   # the block kernels alone (no recording): what a tick's compute costs
        out["kernel_us_per_tick"] = kernel / max(r.last_tick, 1) * 1e6
    return out


def _schedules(n: int, tick0: int = 0) -> list[Any]:
    """n consecutive 17-FTI schedules (four distinct duties) from the real PWM generator."""
    gen = PwmGenerator(load_robot())
    duty = (0.31, -0.22, 0.13, 0.47)
    out = [gen.schedule(tick0 + k, duty) for k in range(n)]
    assert len(out[0].starts_ns) == 17, len(out[0].starts_ns)
    return out


def _plant_costs(n: int) -> dict[str, Any]:
    prm = load_robot()
    res: dict[str, Any] = {}
    for impl, key in (("fast", "fast"), ("reference", "reference")):
        m = n if impl == "fast" else max(n // 10, 20)
        plant = Plant(prm, implementation=impl)
        warm = _schedules(5)
        for s in warm:
            plant.advance(s.tick, s)
        scheds = _schedules(m, tick0=plant.tick)
        t0 = time.perf_counter()
        for s in scheds:
            plant.advance(s.tick, s)
        dt = time.perf_counter() - t0
        res[key] = {"us_per_period": dt / m * 1e6, "rtf": m * TICK_S / dt, "periods": m}
    return res


#: the ROS measurements run in this process (scara_bringup.bench_ros): the benchmark itself stays ROS-free
ROS_BENCH = "scara_bringup.bench_ros"


def _ros_child(args: list[str], result: Path, timeout_s: float) -> dict[str, Any]:
    """Run ``python -m scara_bringup.bench_ros ARGS --result FILE``; its JSON result.

    Past ``timeout_s`` it gets SIGINT (the launcher stops its nodes), SIGKILL 15 s later.
    """
    cmd = [sys.executable, "-m", ROS_BENCH, *args, "--result", str(result)]
    result.parent.mkdir(parents=True, exist_ok=True)
    result.unlink(missing_ok=True)
    p = subprocess.Popen(cmd, env=_child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        try:
            _, err = p.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        raise RuntimeError(f"{ROS_BENCH} {args[0]}: no result within {timeout_s:.0f} s") from None
    if p.returncode != 0 or not result.is_file():
        raise RuntimeError(f"{ROS_BENCH} {args[0]} failed ({p.returncode}): {err.decode()[-500:]}")
    return json.loads(result.read_text())


def _hop_latency(n: int, tmp: Path) -> dict[str, Any]:
    """Ping-pong with scara_ros.bench_hop (WaitSetLoop, CONTROL QoS) between two child processes."""
    rtt = _ros_child(["hop", "--n", str(n)], tmp / "hop.json", 120 + n * 0.01)["rtt_us"]
    hop = sorted(x / 2.0 for x in rtt)
    p99 = hop[min(len(hop) - 1, int(round(0.99 * (len(hop) - 1))))]
    return {"median": statistics.median(hop), "p99": p99, "samples": len(hop),
            "method": "round trip / 2, WaitSetLoop, CONTROL QoS, 3 extra idle subscribers"}


def _graph_run(job: Path, out: Path, stop_tick: int | None, tick_stats: bool = False,
               compose: tuple[tuple[str, ...], ...] = ()) -> dict[str, Any]:
    """One ROS graph run (``scara_bringup.launcher.run_ros``, switched PWM) in a child process: its
    outcome, wall times, CPU per process and peak RSS per node (``scara_bringup.bench_ros graph``);
    ``compose``: the groups of nodes that share a process."""
    _, _, main = from_job_file(job, None)
    stop = main.end_tick if stop_tick is None else stop_tick
    args = ["graph", "--job", str(job), "--out", str(out), "--stop-tick", str(stop)]
    for g in compose:
        args += ["--compose", "+".join(g)]
    # the launcher's own timeout (60 s + 20x the simulated time), the process start-up and the stop on top
    return _ros_child(args + (["--tick-stats"] if tick_stats else []), out.with_name(out.name + ".json"),
                      120.0 + 20.0 * stop * TICK_S)


#: the process layouts measured: separate processes, the drive (servo + plant) composed, all four composed
LAYOUTS = {"separate": (), "composed_drive": (("servo", "plant"),),
           "composed_all": (("main", "axis", "servo", "plant"),)}


def _cpu_us_per_tick(run: dict[str, Any]) -> dict[str, float]:
    """CPU us per simulated tick per process, from the first /clock on where /proc allows (else the
    whole run, start-up included)."""
    cpu = run.get("ticking_cpu_s") or run["cpu_s"]
    return {k: round(v / max(run["end_tick"], 1) * 1e6, 1) for k, v in cpu.items()}


def _ros_layout(job: Path, out: Path, stop_tick: int | None, compose: tuple) -> dict[str, Any]:
    """One timed ROS run of a process layout: RTF over the ticking wall, CPU us per tick per process."""
    r = _graph_run(job, out, stop_tick, compose=compose)
    if r["returncode"] != 0:
        return {"rtf": None, "reason": f"run failed: {r['message']}"}
    sim = r["end_tick"] * TICK_S
    wall = r["ticking_wall_s"] or r["wall_time_s"]
    return {"rtf": sim / wall if wall > 0 else None, "sim_s": sim, "tick_wall_s": wall, "cpu_s": r["cpu_s"],
            "ticking_cpu_s": r.get("ticking_cpu_s"), "cpu_us_per_tick": _cpu_us_per_tick(r), "rss_mb": r["rss_mb"]}


def _composed_layouts(tmp: Path, repeats: int, stop_tick: int | None) -> dict[str, Any]:
    """``ros_composed_*_rtf``: each composed layout ``repeats`` times, the layouts taking turns (a slow
    spell of the machine hits both), the run of median RTF reported with every run's RTF in ``runs``
    (single runs on the shared 2-core VM scatter by +-30 %)."""
    names = [n for n in LAYOUTS if n != "separate"]   # the separate graph: _ros, with start-up and memory
    runs: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    for r in range(repeats):
        for name in names:
            try:
                runs[name].append(_ros_layout(DEFAULT_JOB, tmp / f"ros_{name}_{r}", stop_tick, LAYOUTS[name]))
            except Exception as exc:
                runs[name].append({"rtf": None, "reason": f"{type(exc).__name__}: {exc}"})
    res: dict[str, Any] = {}
    for name in names:
        key = f"ros_{name}_rtf"
        ok = sorted((x for x in runs[name] if x["rtf"] is not None), key=lambda x: x["rtf"])
        if not ok:
            res[key], res[f"{key}_reason"] = None, runs[name][0].get("reason", "")
            continue
        lr = dict(ok[(len(ok) - 1) // 2])
        lr["runs"] = [x["rtf"] for x in runs[name]]
        res[key], res[f"ros_{name}"] = lr.pop("rtf"), lr
    return res


def _ros(job: Path, out: Path, stop_tick: int | None, profile: bool = False) -> dict[str, Any]:
    try:
        short = _graph_run(job, out / "startup", 0)
    except RuntimeError as exc:
        return {"rtf": None, "reason": f"start-up run failed: {exc}"}
    if short["returncode"] != 0:
        return {"rtf": None, "reason": f"start-up run failed: {short['message']}"}
    full = _graph_run(job, out / "full", stop_tick)
    if full["returncode"] != 0:
        return {"rtf": None, "reason": f"run failed: {full['message']}", "startup_s": short["wall_time_s"]}
    sim = full["end_tick"] * TICK_S
    # wall from the first /clock to the last expected message, measured by the launcher
    run_wall = full["ticking_wall_s"]
    if run_wall is None:
        run_wall = full["wall_time_s"] - short["wall_time_s"]
    res = {"rtf": sim / run_wall if run_wall > 0 else None, "startup_s": short["wall_time_s"], "sim_s": sim,
           "wall_s": full["wall_time_s"], "tick_wall_s": run_wall, "cpu_s": full["cpu_s"], "rss_mb": full["rss_mb"],
           "ticking_cpu_s": full.get("ticking_cpu_s"), "cpu_us_per_tick": _cpu_us_per_tick(full)}
    if res["rtf"] is None:
        res["reason"] = f"no ticking wall time measured (first /clock to last message: {run_wall} s)"
    if profile:   # a second, instrumented run (scara_ros.tickstats): the timed run above stays plain
        pr = _graph_run(job, out / "profiled", stop_tick, tick_stats=True)
        if pr["returncode"] == 0:
            res["profile"] = ros_profile(pr["tickstats"], pr["cpu_s"])
            res["profile"]["us_per_tick"] = (pr["ticking_wall_s"] or math.nan) / max(pr["end_tick"], 1) * 1e6
    return res


def _sweep_speedup(tmp: Path, quick: bool) -> dict[str, Any]:
    """The shipped BENCH_SWEEP on 1 and 2 workers (--quick: its runs on a 2 deg move)."""
    spec = load_spec(BENCH_SWEEP)
    if quick:
        job = tmp / "sweep_job.yaml"
        job.write_text(_SHORT_SWEEP_JOB.replace("{deg}", "2.0").replace("{settle}", "0.0"))
        spec = dataclasses.replace(spec, job=str(job))
    walls, sims = {}, {}
    for w in (1, 2):
        t0 = time.perf_counter()
        res = run_sweep(spec, tmp / f"sweep_w{w}", workers=w, progress=False)
        walls[w] = time.perf_counter() - t0
        bad = [r for r in res["rows"] if r["status"] != "ok"]
        if bad:
            raise RuntimeError(f"sweep run failed: {bad[0]['error']}")
        sims[w] = sum(float(r["sim_time_s"]) for r in res["rows"])
    n = len(spec.runs)
    return {"speedup": walls[1] / walls[2], "wall_1_worker_s": walls[1], "wall_2_workers_s": walls[2], "runs": n,
            "runs_per_min_2_workers": n * 60.0 / walls[2], "sim_s": sims[2], "spec": str(BENCH_SWEEP),
            "job": spec.job}


# --------------------------------------------------------------------------- profile


_GROUPS = (
    ("plant", ("scara_plant",)),
    ("servo", ("scara_servo",)),
    ("axis", ("scara_axis",)),
    ("main", ("scara_main",)),
    ("pi/converters", ("scara_common/pi.py", "scara_common/converters.py")),
    ("wire encoding", ("scara_common/msgfields.py",)),
    ("CDR serialisation", ("scara_record/cdr.py",)),
    ("bag writing", ("scara_record/bag.py", "rosbags")),
    ("engine loop", ("scara_engine/inprocess.py",)),
    ("numpy", ("numpy",)),
)


def profile_table(end_tick: int, mode: str = "switched") -> list[tuple[str, float, float]]:
    """cProfile of the in-process tick loop: [(group, tottime s, share)] sorted by time."""
    prm, plan, _ = from_job_file(DEFAULT_JOB, None)
    with tempfile.TemporaryDirectory() as tmp:
        warm = build_cores(prm, plan, mode=mode)
        with BagWriter(Path(tmp) / "warm") as w:
            run_cores(warm, w.write, end_tick=10)
        cores = build_cores(prm, plan, mode=mode)
        prof = cProfile.Profile()
        with BagWriter(Path(tmp) / "bag") as w:
            prof.enable()
            run_cores(cores, w.write, end_tick=end_tick)
            prof.disable()
    st = pstats.Stats(prof)
    sums: dict[str, float] = {}
    total = 0.0
    for (fname, _, _), (_, _, tt, _, _) in st.stats.items():  # type: ignore[attr-defined]
        total += tt
        group = "other (builtins, struct, ...)"
        for g, keys in _GROUPS:
            if any(k in fname for k in keys):
                group = g
                break
        sums[group] = sums.get(group, 0.0) + tt
    rows = sorted(((g, t, t / total if total else 0.0) for g, t in sums.items()), key=lambda r: -r[1])
    top = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:15]  # type: ignore[attr-defined]
    print(f"\ncProfile of run_cores, {mode}, {end_tick} ticks (profiled: ~2x slower than unprofiled)")
    print(f"{'group':32s} {'tottime s':>10s} {'share':>7s} {'us/tick':>8s}")
    for g, t, s in rows:
        print(f"{g:32s} {t:10.3f} {s:7.1%} {t / end_tick * 1e6:8.1f}")
    print(f"\n{'top functions by tottime':70s} {'calls':>8s} {'tottime s':>10s}")
    for (fname, line, func), (_, nc, tt, _, _) in top:
        where = f"{Path(fname).parent.name}/{Path(fname).name}:{line}({func})"
        print(f"{where[-70:]:70s} {nc:8d} {tt:10.3f}")
    return rows


# --------------------------------------------------------------------------- ROS profile

_ROS_NODES = ("scara_plant", "scara_servo", "scara_axis", "scara_main", "scara_recorder")
_ROS_COLS = ("wait", "take", "decode", "step", "convert", "publish", "write")


def _pairs(d: dict[str, Any], kind: str, topic: str) -> dict[int, int]:
    """tick -> first timestamp (ns) of ``kind`` (pub/arr) of ``topic`` in one node's tick stats."""
    out: dict[int, int] = {}
    for k, t in d.get(kind, {}).get(topic, []):
        out.setdefault(k, t)
    return out


def _med(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def ros_profile(d: dict[str, dict[str, Any]], cpu_s: dict[str, float] | None = None) -> dict[str, Any]:
    """Per-node us per tick by phase and the critical path from the tick stats of a ``run_ros(...,
    tick_stats=True)`` run (``d``: node -> the summary each process wrote, scara_ros.tickstats).

    Critical path per tick k (monotonic timestamps, system-wide): plant publishes sensors k ->
    servo wakes with it (hop) -> servo publishes pwm k -> plant wakes with it (hop) -> plant
    publishes sensors k+1; on k % 8 == 0 the axis (sensors k -> speed command k -> servo) joins
    when the servo receives its speed command after the sensors.
    """
    nodes: dict[str, Any] = {}
    for n in _ROS_NODES:
        if n in d:
            s = d[n]
            nodes[n] = {"ticks": s["ticks"], **{p: s["per_tick"][p]["p50_us"] for p in _ROS_COLS},
                        "mean_busy_us": sum(s["per_tick"][p]["mean_us"] for p in _ROS_COLS if p != "wait"),
                        "cpu_s_run": round(s["cpu_s"]["user"] + s["cpu_s"]["system"], 3),
                        "involuntary_ctx": s["ctx_switches"]["involuntary"]}
    crit: dict[str, Any] = {}
    pl, sv, ax = d.get("scara_plant"), d.get("scara_servo"), d.get("scara_axis")
    if pl and sv:
        p_sens = _pairs(pl, "pub", c.TOPIC_SENSORS)
        s_sens = _pairs(sv, "arr", c.TOPIC_SENSORS)
        s_pwm = _pairs(sv, "pub", c.TOPIC_PWM)
        p_pwm = _pairs(pl, "arr", c.TOPIC_PWM)
        s_speed = _pairs(sv, "arr", c.TOPIC_SPEED_COMMAND)
        rows: dict[str, list[float]] = {k: [] for k in ("hop_sensors", "servo_turn", "hop_pwm", "plant_turn",
                                                         "period", "period_axis_tick", "axis_wait")}
        for k in sorted(p_sens):
            if k < 10 or k + 1 not in p_sens or k not in s_pwm or k not in p_pwm or k not in s_sens:
                continue   # start-up ticks are not steady state
            start = max(s_sens[k], s_speed.get(k, 0) if k % 8 == 0 else 0)
            rows["hop_sensors"].append((s_sens[k] - p_sens[k]) / 1e3)
            rows["servo_turn"].append((s_pwm[k] - start) / 1e3)
            rows["hop_pwm"].append((p_pwm[k] - s_pwm[k]) / 1e3)
            rows["plant_turn"].append((p_sens[k + 1] - p_pwm[k]) / 1e3)
            per = (p_sens[k + 1] - p_sens[k]) / 1e3
            rows["period"].append(per)
            if k % 8 == 0:
                rows["period_axis_tick"].append(per)
                rows["axis_wait"].append(max(0, start - s_sens[k]) / 1e3)
        crit = {f"{k}_us": _med(v) for k, v in rows.items()}
        crit["mean_period_us"] = statistics.fmean(rows["period"]) if rows["period"] else math.nan
        if ax:
            a_sens, a_pub = _pairs(ax, "arr", c.TOPIC_ENCODER), _pairs(ax, "pub", c.TOPIC_SPEED_COMMAND)
            crit["axis_hop_sensors_us"] = _med([(a_sens[k] - p_sens[k]) / 1e3 for k in a_sens if k in p_sens])
            crit["axis_turn_us"] = _med([(a_pub[k] - a_sens[k]) / 1e3 for k in a_pub if k in a_sens])
            crit["axis_hop_speed_us"] = _med([(s_speed[k] - a_pub[k]) / 1e3 for k in s_speed if k in a_pub])
    return {"nodes": nodes, "critical_path": crit, "cpu_s": cpu_s or {}}


def print_ros_profile(prof: dict[str, Any]) -> None:
    print("\nROS graph, us per tick of each node (median over its ticks; tick = one primary output)")
    print(f"{'node':15s} {'ticks':>6s} " + " ".join(f"{c:>8s}" for c in _ROS_COLS) + f" {'busy':>7s} {'cpu s':>6s}")
    for n, r in prof["nodes"].items():
        print(f"{n:15s} {r['ticks']:6d} " + " ".join(f"{r[c]:8.1f}" for c in _ROS_COLS)
              + f" {r['mean_busy_us']:7.1f} {r['cpu_s_run']:6.2f}")
    cp = prof["critical_path"]
    if cp:
        print("\ncritical path (median us): plant sensors k -> servo wake {hop_sensors_us:.0f}, servo turn "
              "{servo_turn_us:.0f}, -> plant wake {hop_pwm_us:.0f}, plant turn {plant_turn_us:.0f}; period "
              "{period_us:.0f} (mean {mean_period_us:.0f}), at k % 8 == 0 {period_axis_tick_us:.0f} "
              "(servo waits {axis_wait_us:.0f} for the axis)".format(**cp))
        if "axis_turn_us" in cp:
            print("axis at k % 8 == 0: sensors hop {axis_hop_sensors_us:.0f}, turn {axis_turn_us:.0f}, speed command "
                  "hop {axis_hop_speed_us:.0f}".format(**cp))
    if prof.get("cpu_s"):
        print("CPU s per process (whole run incl. imports): "
              + ", ".join(f"{k} {v:.2f}" for k, v in prof["cpu_s"].items()))


# --------------------------------------------------------------------------- main


def run_bench(out: Path, *, quick: bool = False, ros: bool = True, profile: bool = False) -> dict[str, Any]:
    """Run every measurement; return the JSON dict (also written to ``out``)."""
    res: dict[str, Any] = {"quick": quick, "job": str(DEFAULT_JOB)}
    end = 400 if quick else None
    reps = 1 if quick else REPEATS
    with tempfile.TemporaryDirectory(prefix="scara_bench_") as tmpd:
        tmp = Path(tmpd)
        # load the numba kernels of both modes first: the first call of each costs ~0.3 s (cache load)
        for impl in ("fast", "reference"):
            _inprocess_rtf(DEFAULT_JOB, tmp / f"warm_s_{impl}", "switched", 20, impl)
            _inprocess_rtf(DEFAULT_JOB, tmp / f"warm_a_{impl}", "averaged", 20, impl)
        for mode in ("switched", "averaged"):
            # median of REPEATS runs: single runs on the shared 2-core VM scatter by +-30 %
            runs = [_inprocess_rtf(DEFAULT_JOB, tmp / f"inproc_{mode}_{i}", mode, end, "fast") for i in range(reps)]
            r = sorted(runs, key=lambda x: x["rtf"])[len(runs) // 2]
            r["rtf_samples"] = [x["rtf"] for x in runs]
            res[f"inprocess_{mode}_rtf"] = r["rtf"]
            res[f"inprocess_{mode}"] = r
            r = _inprocess_rtf(DEFAULT_JOB, tmp / f"inproc_ref_{mode}", mode, end, "reference")
            res[f"inprocess_reference_{mode}_rtf"] = r["rtf"]
            res[f"inprocess_reference_{mode}"] = r
        # a sweep run's recording: the observation topics only (median of REPEATS, as above)
        runs = [_inprocess_rtf(DEFAULT_JOB, tmp / f"inproc_observe_{i}", "averaged", end, "fast", OBSERVE_TOPICS)
                for i in range(reps)]
        r = sorted(runs, key=lambda x: x["rtf"])[len(runs) // 2]
        r["rtf_samples"] = [x["rtf"] for x in runs]
        r["topics"] = list(OBSERVE_TOPICS)
        res["inprocess_averaged_observe_rtf"] = r["rtf"]
        res["inprocess_averaged_observe"] = r

        pc = _plant_costs(200 if quick else 5000)
        res["plant_period_us"] = pc["fast"]["us_per_period"]
        res["plant_fast_rtf"] = pc["fast"]["rtf"]
        res["reference_numpy_rtf"] = pc["reference"]["rtf"]
        res["reference_numpy_period_us"] = pc["reference"]["us_per_period"]

        # short: five fig8 moves (4.9 s simulated), long: 21 (19.5 s): long enough that the
        # per-run fixed cost (bag open, URDF) does not hide how the cost grows with duration
        short_job, long_job = tmp / "short_job.yaml", tmp / "long_job.yaml"
        short_job.write_text(_LONG_JOB)
        moves = _LONG_JOB[_LONG_JOB.index("motions:\n") + len("motions:\n"):_LONG_JOB.index("settle:")]
        there_and_back = "".join(moves.splitlines(keepends=True)[:4])   # a100, home, a100, home
        long_job.write_text(_LONG_JOB.replace(moves, there_and_back * 5 + moves.splitlines(keepends=True)[0]))
        shorts, longs = [], []
        for i in range(reps):   # interleaved, so a slow spell of the machine hits both
            if quick:
                shorts.append(_run_child(DEFAULT_JOB, tmp / f"short{i}", "switched", 200))
                longs.append(_run_child(DEFAULT_JOB, tmp / f"long{i}", "switched", 800))
            else:
                shorts.append(_run_child(short_job, tmp / f"short{i}", "switched", None))
                longs.append(_run_child(long_job, tmp / f"long{i}", "switched", None))

        def cost(rs: list[dict[str, Any]], stat: Any = min) -> float:
            # min: the machine's noise only ever adds time, so the least disturbed run of each job
            # is the best estimate of its own cost (the median is kept in the JSON too)
            return stat([r["wall_s"] / r["sim_s"] for r in rs])

        short, long = (max(rs, key=lambda r: r["peak_rss_mb"]) for rs in (shorts, longs))
        res["cost_per_sim_s_ratio_long_vs_short"] = cost(longs) / cost(shorts)
        res["long_vs_short"] = {"short": shorts, "long": longs, "short_wall_per_sim_s": cost(shorts),
                                "long_wall_per_sim_s": cost(longs), "statistic": f"min of {reps}",
                                "ratio_of_medians": cost(longs, _med) / cost(shorts, _med)}

        res["sweep_speedup"] = res["sweep_runs_per_min"] = None
        try:
            sw = _sweep_speedup(tmp, quick)
            res["sweep_speedup"] = sw["speedup"]
            res["sweep_runs_per_min"] = sw["runs_per_min_2_workers"]
            res["sweep"] = sw
        except Exception as exc:  # report, keep measuring
            res["sweep_speedup_reason"] = res["sweep_runs_per_min_reason"] = f"{type(exc).__name__}: {exc}"

        res["peak_rss_mb"] = {"inprocess": long["peak_rss_mb"], "inprocess_short_job": short["peak_rss_mb"],
                              "ros": None}
        res["ros_switched_rtf"] = None
        res["ros_startup_s"] = None
        res["ros_hop_latency_us"] = None
        if ros:
            try:
                res["ros_hop_latency_us"] = _hop_latency(200 if quick else 2000, tmp)
            except Exception as exc:
                res["ros_hop_latency_us_reason"] = f"{type(exc).__name__}: {exc}"
            res.update(_composed_layouts(tmp, 1 if quick else REPEATS, 100 if quick else None))
            try:
                rr = _ros(DEFAULT_JOB, tmp / "ros", 100 if quick else None, profile=profile)
                res["ros_switched_rtf"] = rr.pop("rtf")
                res["ros_startup_s"] = rr.get("startup_s")
                res["peak_rss_mb"]["ros"] = rr.get("rss_mb")
                res["ros"] = rr
                res["ros_timing_method"] = ("tick wall = RosRunResult.ticking_wall_s (first /clock to the last "
                                            "expected message); start-up = wall of a stop_tick 0 run")
                if res["ros_switched_rtf"] is None:
                    res["ros_switched_rtf_reason"] = rr.get("reason") or "the ROS run gave no measurement"
            except Exception as exc:
                res["ros_switched_rtf_reason"] = f"{type(exc).__name__}: {exc}"
            _floor(res)
            _composed_floors(res)
            res.update(bench_realtime.measure(_ros_child, tmp, quick))
        else:
            res["ros_switched_rtf_reason"] = res["ros_hop_latency_us_reason"] = "skipped (--no-ros)"
        if res["ros_startup_s"] is None:   # the start-up run is part of the graph measurement
            res["ros_startup_s_reason"] = res.get("ros_switched_rtf_reason") or "the start-up run gave no measurement"
    res["machine"] = _machine()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2, default=str) + "\n")
    return res


def _floor(res: dict[str, Any]) -> None:
    """``ros_floor_rtf``: 0.2 ms / (2 one-way hops + the compiled cores' time per tick), the most two hops
    per tick allow the separate-process graph; ``ros_floor_ratio``: what it reaches of that."""
    hop = (res.get("ros_hop_latency_us") or {}).get("median")
    core = (res.get("inprocess_switched") or {}).get("kernel_us_per_tick")
    res["ros_cpu_us_per_tick"] = (res.get("ros") or {}).get("cpu_us_per_tick")
    if hop is None or core is None:
        res["ros_floor_rtf"] = res["ros_floor_ratio"] = None
        res["ros_floor_rtf_reason"] = "no hop latency or kernel time measured"
        return
    res["ros_floor_rtf"] = TICK_S * 1e6 / (2.0 * hop + core)
    res["ros_floor"] = {"hop_us": hop, "cores_us_per_tick": core,
                        "formula": "0.2 ms / (2 x one-way hop + compiled cores per tick)"}
    rtf = res.get("ros_switched_rtf")
    res["ros_floor_ratio"] = rtf / res["ros_floor_rtf"] if rtf is not None else None


def _composed_floors(res: dict[str, Any]) -> None:
    """``ros_composed_floor``: what the composed layouts' measured costs allow (RTF), two bounds each.

    CPU: the processes' CPU per tick (every thread, /proc) against the cores: RTF <= cores x 0.2 ms /
    sum of CPU per tick; ``process_rtf``: 0.2 ms / the largest process's CPU per tick, an estimate
    only (its Fast DDS threads run beside its Python thread on the other core, and its CPU after the
    last tick, the bag's close, is counted: the recorder of an all-composed fig8 run exceeds it).
    Latency (composed drive, lockstep): every 8 ticks the servo waits for the axis, two hops:
    RTF <= 1.6 ms / (2 hops + 8 x the drive process's CPU per tick).
    """
    hop = (res.get("ros_hop_latency_us") or {}).get("median")
    cores = os.cpu_count() or 1
    out: dict[str, Any] = {"cores": cores}
    for name in ("composed_drive", "composed_all"):
        cpu = (res.get(f"ros_{name}") or {}).get("cpu_us_per_tick") or {}
        if not cpu:
            continue
        total, top = sum(cpu.values()), max(cpu, key=cpu.get)
        f: dict[str, Any] = {"cpu_rtf": cores * TICK_S * 1e6 / total, "cpu_us_per_tick": total,
                             "process_rtf": TICK_S * 1e6 / cpu[top], "busiest": top}
        if name == "composed_drive" and hop is not None and "servo+plant" in cpu:
            f["latency_rtf"] = 8 * TICK_S * 1e6 / (2.0 * hop + 8.0 * cpu["servo+plant"])
        out[name] = f
    res["ros_composed_floor"] = out


def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items() if not isinstance(x, (dict, list)) and k != "method")
    return str(v)


def print_table(res: dict[str, Any]) -> None:
    print(f"\n{'measurement':38s} value")
    for k in KEYS:
        print(f"{k:38s} {_fmt(res.get(k))}")
        reason = res.get(f"{k}_reason")
        if reason:
            print(f"{'':38s} ({reason})")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--child":
        return _child_main(argv[1], argv[2], argv[3], int(argv[4]))
    ap = inputfile.ArgumentParser(prog="scripts/bench", description=__doc__.splitlines()[0],
                                  epilog=inputfile.exit_status_help())
    ap.add_argument("--quick", action="store_true", help="short runs (seconds, for tests)")
    ap.add_argument("--out", default="runs/bench.json", help="JSON output (default runs/bench.json)")
    ap.add_argument("--profile", action="store_true", help="cProfile table of the in-process tick loop")
    ap.add_argument("--no-ros", action="store_true", help="skip the ROS graph measurements")
    a = ap.parse_args(argv)
    res = run_bench(Path(a.out), quick=a.quick, ros=not a.no_ros, profile=a.profile)
    print_table(res)
    if a.profile and res.get("ros", {}).get("profile"):
        print_ros_profile(res["ros"]["profile"])
    if a.profile:
        res["profile"] = [{"group": g, "tottime_s": t, "share": s}
                          for g, t, s in profile_table(400 if a.quick else 3000)]
        Path(a.out).write_text(json.dumps(res, indent=2, default=str) + "\n")
    print(f"\n{a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
