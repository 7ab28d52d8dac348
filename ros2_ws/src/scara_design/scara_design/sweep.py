"""Parameter sweeps with the in-process engine (Section V: "changing various actuators, trajectory
plans, control gains").

``scripts/sweep SPEC.yaml [--workers N] [--scheduler ADDRESS] [--out DIR]``. The spec (format in
docs/design_tools.md) names a base job and robot file and a grid (full factorial) or a seeded random
sample over parameters:

=========================== =========================================================================
``speed_pct``, ``accel_pct`` speed / acceleration % of every motion of the job
``payload_kg``               payload of every motion (kg)
``motor.A`` .. ``motor.W``   a motor of the catalog (:mod:`scara_design.catalog`) for that axis
anything else                a dotted key of the robot file, e.g. ``gains_si.speed_kp_A_s_per_rad[0]``
                             or a whole list ``gains_si.position_kp_per_s``
=========================== =========================================================================

Each run gets its own robot file (``OUT/runs/<run_id>/robot.yaml``, validated by ``load_robot``),
runs the engine (``averaged`` PWM by default) and yields one CSV row (:data:`METRICS`). A run
records only what its summary and metrics read, :data:`OBSERVE_TOPICS` (plus /diagnostics and
/robot_description): the 5 kHz topics (/scara/sensors, /scara/pwm) and the other observation
topics are computed and not written, unless the spec keeps the bags (``keep_bags: true``: the
full bag, for scripts/report); the numbers are the same either way. The
``run_id`` is a hash of the run's parameters, the base files' contents and the options, so a
sweep restarted on the same ``OUT`` skips every row already in ``OUT/results.csv``. Every executed
run also appends its id to ``OUT/executions.log``. Runs go to a ``ProcessPoolExecutor``
(``--workers``, default = cores) or, with ``--scheduler``, to a dask.distributed cluster through
the same submit/futures interface. Afterwards one PNG per metric (``OUT/plot_<metric>.png``, the
metric against each swept parameter) and ``OUT/best.json`` (the best run per metric) are written.

Metrics (per run; "moving axis": its planned position changes in the job's last motion):

=============================== =========================================================================
final_tcp_error_mm              |P(q_final) - P(q_target)| (x y z, mm), from summary.json
max_following_error_pulses      max over axes of summary.json's per-axis max |r_k - counts(k)|
settling_time_s                 time after the end of the last motion at which the TCP error
                                |P(q_des(t)) - P(q(t))| (x y z) enters the band ``settle_band_mm``
                                (default 0.05 mm, the paper's Fig. 11 level) for good; 0 if it is
                                inside from the motion end on; NaN if it is outside at the end
overshoot_pct                   max over moving axes of max(0, max_t s (q(t) - q1)) / |q1 - q0| * 100
                                over the last motion q0 -> q1 and after it (s = sign(q1 - q0))
peak_torque_ratio               max over axes of peak |K_t I_a| / rated torque
peak_capacity_ratio             max over axes of peak |K_t I_a| / peak capacity (current limit x K_t)
rms_torque_ratio                max over axes of RMS K_t I_a / rated torque (over the run)
energy_J                        sum over axes of the electrical input int V_a I_a dt from the motor
                                equation V_a = R_a I_a + L_a dI_a/dt + K_b w (Eq. 15) on /scara/motor_states
                                (1 kHz: I_a = effort / K_t, w = velocity): int (R_a I_a^2 + K_b w I_a) dt
                                (trapezoid) + L_a (I_a,end^2 - I_a,0^2) / 2 (net; regeneration negative)
faults                          number of faults in summary.json
=============================== =========================================================================
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as cf_as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scara_common.params import DEFAULT_PATH
from scara_common.records import TOPIC_DESIRED, TOPIC_ENCODER, TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_SETPOINT
from scara_common.timebase import TICK_NS
from scara_engine.compiled import run_compiled, warm_up
from scara_main.job import load_job
from scara_main.planner import Plan

from scara_design.catalog import axis_index, get_dotted, load_catalog, load_raw, write_robot_file
from scara_design.figures import plt
from scara_design.rundata import load_run, settling_time, tcp_error_norm_mm
from scara_design.sizing import job_with
from scara_design.summary import summarize_run

__all__ = [
    "METRICS",
    "OBSERVE_TOPICS",
    "JOB_KEYS",
    "RunSpec",
    "SweepSpec",
    "load_spec",
    "make_task",
    "expand",
    "run_id",
    "execute_run",
    "run_metrics",
    "electrical_energy",
    "run_sweep",
    "read_rows",
    "best_runs",
    "main",
]

METRICS = (
    "final_tcp_error_mm",
    "max_following_error_pulses",
    "settling_time_s",
    "overshoot_pct",
    "peak_torque_ratio",
    "peak_capacity_ratio",
    "rms_torque_ratio",
    "energy_J",
    "faults",
)
#: what a run's summary and metrics read (scara_design.summary, :func:`run_metrics`): a run that does not
#: keep its bag records only these (plus /diagnostics and /robot_description, always recorded)
OBSERVE_TOPICS = (TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_DESIRED, TOPIC_SETPOINT, TOPIC_ENCODER)
STATUS_COLUMNS = ("status", "error", "sim_time_s", "wall_time_s")
JOB_KEYS = ("speed_pct", "accel_pct", "payload_kg")
MOTOR_PREFIX = "motor."
CSV_NAME = "results.csv"
LOG_NAME = "executions.log"
DEFAULT_BAND_MM = 0.05


# --------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class RunSpec:
    """What every run of a sweep or a tuning study shares: the spec file, the base job and robot
    files, the PWM mode, the settle band (mm) and whether run bags are kept."""

    path: str
    job: str
    robot: str
    mode: str
    settle_band_mm: float
    keep_bags: bool


@dataclass(frozen=True)
class SweepSpec(RunSpec):
    """A parsed sweep spec. ``keys``: swept parameters in spec order; ``runs``: their value sets."""

    keys: tuple[str, ...]
    runs: tuple[dict[str, Any], ...]


def _resolve(base: Path, p: str | None) -> str | None:
    if p is None:
        return None
    q = Path(p)
    return str(q if q.is_absolute() else (base / q).resolve())


def _sample(rng: np.random.Generator, key: str, dist: Any) -> Any:
    if isinstance(dist, list):
        return dist[int(rng.integers(len(dist)))]
    if not isinstance(dist, dict) or len(dist) != 1:
        raise ValueError(f"random.params.{key}: expected a list (choice) or one of "
                         "{uniform: [lo, hi]}, {log_uniform: [lo, hi]}, {int_uniform: [lo, hi]}, {choice: [...]}")
    (kind, arg), = dist.items()
    if kind == "choice":
        return _sample(rng, key, list(arg))
    lo, hi = arg
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    if kind == "log_uniform":
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if kind == "int_uniform":
        return int(rng.integers(int(lo), int(hi) + 1))
    raise ValueError(f"random.params.{key}: unknown distribution {kind!r}")


def _check_key(key: str, raw_robot: dict[str, Any], catalog: dict[str, Any], values: Iterable[Any]) -> None:
    if key in JOB_KEYS:
        return
    if key.startswith(MOTOR_PREFIX):
        axis_index(key[len(MOTOR_PREFIX):])
        for v in values:
            if v not in catalog:
                raise ValueError(f"{key}: motor {v!r} is not in the catalog (have {sorted(catalog)})")
        return
    get_dotted(raw_robot, key)  # KeyError with the key if the robot file has no such entry


def load_spec(path: str | Path) -> SweepSpec:
    """Parse and check a sweep spec (paths relative to the spec file); ``ValueError`` on a bad spec."""
    path = Path(path)
    d = yaml.safe_load(path.read_text())
    known = {"job", "robot", "mode", "settle_band_mm", "keep_bags", "grid", "random"}
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a sweep spec must be a mapping")
    if unknown := sorted(set(d) - known):
        raise ValueError(f"{path}: unknown keys {unknown} (expected {sorted(known)})")
    if "job" not in d:
        raise ValueError(f"{path}: job: missing")
    base = path.resolve().parent
    job = _resolve(base, d["job"])
    robot = _resolve(base, d.get("robot")) or str(DEFAULT_PATH)
    mode = d.get("mode", "averaged")
    if mode not in ("averaged", "switched"):
        raise ValueError(f"{path}: mode must be 'averaged' or 'switched', got {mode!r}")
    if ("grid" in d) == ("random" in d):
        raise ValueError(f"{path}: give exactly one of 'grid' or 'random'")
    if "grid" in d:
        grid = d["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ValueError(f"{path}: grid must map parameter -> list of values")
        keys = tuple(grid)
        for k in keys:
            if not isinstance(grid[k], list) or not grid[k]:
                raise ValueError(f"{path}: grid.{k}: must be a non-empty list of values")
        runs = tuple(dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(grid[k] for k in keys)))
    else:
        r = d["random"]
        if not isinstance(r, dict) or not {"seed", "count", "params"} <= set(r):
            raise ValueError(f"{path}: random needs seed, count and params")
        keys = tuple(r["params"])
        rng = np.random.default_rng(int(r["seed"]))
        runs = tuple({k: _sample(rng, k, r["params"][k]) for k in keys} for _ in range(int(r["count"])))
    raw = load_raw(robot)
    catalog = load_catalog()
    for k in keys:
        _check_key(k, raw, catalog, (run[k] for run in runs))
    band = float(d.get("settle_band_mm", DEFAULT_BAND_MM))
    return SweepSpec(str(path), job, robot, mode, band, bool(d.get("keep_bags", False)), keys, runs)


def _digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_id(spec: RunSpec, values: dict[str, Any]) -> str:
    """Stable id of one run: hash of its parameters, the job and robot file contents and the options."""
    key = {"params": values, "job": _digest(spec.job), "robot": _digest(spec.robot), "mode": spec.mode,
           "band_mm": spec.settle_band_mm}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def make_task(spec: RunSpec, values: dict[str, Any], out: str | Path) -> dict[str, Any]:
    """The task (a plain dict, picklable) of the run of ``spec`` with ``values``, under ``out``."""
    return {"run_id": run_id(spec, values), "values": values, "job": spec.job, "robot": spec.robot,
            "mode": spec.mode, "band_mm": spec.settle_band_mm, "keep_bag": spec.keep_bags,
            "out": str(Path(out).resolve())}


def expand(spec: SweepSpec, out: str | Path) -> list[dict[str, Any]]:
    """One task (:func:`make_task`) per run of the spec."""
    return [make_task(spec, v, out) for v in spec.runs]


# --------------------------------------------------------------------------- one run


def _split(values: dict[str, Any]) -> tuple[dict[str, Any], dict[str, str], dict[str, Any]]:
    job_changes, motors, overrides = {}, {}, {}
    for k, v in values.items():
        if k in JOB_KEYS:
            job_changes[k] = v
        elif k.startswith(MOTOR_PREFIX):
            motors[k[len(MOTOR_PREFIX):]] = v
        else:
            overrides[k] = copy.deepcopy(v)
    return job_changes, motors, overrides


def run_metrics(run_dir: str | Path, params, plan, band_mm: float = DEFAULT_BAND_MM, run=None) -> dict[str, float]:
    """The :data:`METRICS` of a finished run (``run_dir/bag``, ``run_dir/summary.json``) and its plan.

    ``run``: the run already loaded (:func:`scara_design.rundata.load_run`), else it is read.
    """
    tick_s = TICK_NS * 1e-9

    run = run if run is not None else load_run(run_dir, params)
    s = run.summary
    rated = params.motor_array("rated_torque_Nm")
    kt = params.motor_array("kt_Nm_per_A")
    tau = run.motor_torque
    m: dict[str, float] = {}
    m["final_tcp_error_mm"] = float(s.get("final_tcp_error_mm", math.nan))
    fe = s.get("max_following_error_pulses", {})
    m["max_following_error_pulses"] = float(max(fe.values())) if fe else math.nan
    # settling: the TCP error against the plan sampled at the actual stamps
    err = tcp_error_norm_mm(run, plan)
    bounds = plan.segment_bounds()
    t_end_motion = bounds[-1][1] * tick_s if bounds else 0.0
    m["settling_time_s"] = settling_time(run.t_joint, err, t_end_motion, band_mm)
    # overshoot of the last motion per moving axis
    over = 0.0
    if bounds:
        s0, e0, _ = bounds[-1]
        q0 = plan.sample(s0 * tick_s)[0]
        q1 = plan.sample(e0 * tick_s)[0]
        sel = run.t_joint >= s0 * tick_s - 1e-12
        for i in range(4):
            d = q1[i] - q0[i]
            if abs(d) > 1e-9 and sel.any():
                exc = np.max(np.sign(d) * (run.q[sel, i] - q1[i]))
                over = max(over, max(0.0, float(exc)) / abs(d) * 100.0)
    m["overshoot_pct"] = over
    if len(tau):
        peak = np.max(np.abs(tau), axis=0)
        m["peak_torque_ratio"] = float(np.max(peak / rated))
        m["peak_capacity_ratio"] = float(np.max(peak / (np.asarray(params.drive.current_limit_A) * kt)))
        m["rms_torque_ratio"] = float(np.max(np.sqrt(np.mean(tau**2, axis=0)) / rated))
    else:
        m["peak_torque_ratio"] = m["peak_capacity_ratio"] = m["rms_torque_ratio"] = math.nan
    m["energy_J"] = electrical_energy(params, run.t_motor, run.motor_speed, tau)
    m["faults"] = float(len(run.faults))
    return m


def electrical_energy(params, t: np.ndarray, w: np.ndarray, tau: np.ndarray) -> float:
    """The ``energy_J`` metric: sum over axes of int V_a I_a dt with V_a = R_a I_a + L_a dI_a/dt + K_b w,
    from motor samples (stamps ``t`` s, motor speeds ``w`` rad/s, torques ``tau`` = K_t I_a N m, (N, 4));
    NaN without two samples."""
    if len(t) < 2:
        return math.nan
    cur = tau / params.motor_array("kt_Nm_per_A")
    p = params.motor_array("resistance_ohm") * cur * cur + params.motor_array("kb_V_s_per_rad") * w * cur
    dt = np.diff(t)[:, None]
    ohmic_emf = np.sum(0.5 * (p[1:] + p[:-1]) * dt)
    magnetic = np.sum(0.5 * params.motor_array("inductance_H") * (cur[-1] ** 2 - cur[0] ** 2))
    return float(ohmic_emf + magnetic)


def _engine_run(plan, run_dir: Path, mode: str, topics: Sequence[str] | None = None) -> None:
    # the compiled twin of the in-process engine: byte-identical bags (scara_engine.compiled);
    # ``topics``: the recorded subset (None: the full bag)
    summarize_run(run_compiled(plan, out_dir=run_dir, mode=mode, progress=False, topics=topics))


def execute_run(task: dict[str, Any], engine: Callable[..., None] | None = None) -> dict[str, Any]:
    """Run one task of :func:`expand` and return its CSV row (never raises: errors go in the row)."""
    t0 = time.perf_counter()
    out = Path(task["out"])
    run_dir = out / "runs" / task["run_id"]
    row: dict[str, Any] = {"run_id": task["run_id"], **task["values"]}
    try:
        with (out / LOG_NAME).open("a") as fh:
            fh.write(f"{task['run_id']} {os.getpid()}\n")
        if run_dir.exists():
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True)
        job_changes, motors, overrides = _split(task["values"])
        # the engine copies the robot file of the run to run_dir/robot.yaml
        params = write_robot_file(run_dir / "sweep_robot.yaml", task["robot"], overrides, motors)
        job = job_with(load_job(task["job"], params), **job_changes)
        plan = Plan(params, job)
        if engine is None:   # the full bag only when it is kept
            _engine_run(plan, run_dir, task["mode"], None if task.get("keep_bag") else OBSERVE_TOPICS)
        else:
            engine(plan, run_dir, task["mode"])
        row.update(run_metrics(run_dir, params, plan, task["band_mm"]))
        summary = json.loads((run_dir / "summary.json").read_text())
        row.update(status="ok", error="", sim_time_s=summary.get("sim_time_s", math.nan))
    except Exception as exc:  # one bad setting must not stop the sweep
        row.update({k: math.nan for k in METRICS})
        row.update(status="error", error=f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500],
                   sim_time_s=math.nan)
        (run_dir / "error.txt").parent.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(traceback.format_exc())
    row["wall_time_s"] = time.perf_counter() - t0
    if not task.get("keep_bag") and (run_dir / "bag").exists():
        shutil.rmtree(run_dir / "bag")
    return row


# --------------------------------------------------------------------------- CSV, plots, best


def columns(spec: SweepSpec) -> list[str]:
    return ["run_id", *spec.keys, *METRICS, *STATUS_COLUMNS]


def _cell(v: Any) -> str:
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    if isinstance(v, float):  # np.float64 too: write the plain float, not "np.float64(...)"
        return repr(float(v))
    return str(v)


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """Rows of a results CSV (strings), [] if it does not exist."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _num(v: str) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def best_runs(rows: Sequence[dict[str, str]], keys: Sequence[str]) -> dict[str, Any]:
    """Per metric, the ok run with the lowest finite value (fault-free runs preferred, except for ``faults``)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out: dict[str, Any] = {}
    for metric in METRICS:
        pool = ok
        if metric != "faults":
            clean = [r for r in ok if _num(r.get("faults", "nan")) == 0]
            pool = clean or ok
        cands = [r for r in pool if math.isfinite(_num(r.get(metric, "nan")))]
        if not cands:
            continue
        b = min(cands, key=lambda r: _num(r[metric]))
        out[metric] = {"run_id": b["run_id"], "value": _num(b[metric]), "params": {k: b.get(k) for k in keys}}
    return out


def _plot_metric(rows: Sequence[dict[str, str]], keys: Sequence[str], out: Path, metric: str) -> Path:
    """``plot_<metric>.png``: one metric against each swept parameter (one subplot per parameter)."""
    pyplot = plt()
    ok = [r for r in rows if r.get("status") == "ok"]
    fig, axs = pyplot.subplots(1, max(1, len(keys)), figsize=(4.2 * max(1, len(keys)), 3.6), squeeze=False)
    fig.suptitle(f"{metric} against the swept parameters ({len(ok)} runs)")
    y = np.array([_num(r[metric]) for r in ok])
    for ax, k in zip(axs[0], keys, strict=False):
        xs = [r[k] for r in ok]
        num = np.array([_num(x) for x in xs])
        if len(xs) and np.all(np.isfinite(num)):
            ax.plot(num, y, "o", ms=4)
        else:
            cats = sorted(set(xs))
            ax.plot([cats.index(x) for x in xs], y, "o", ms=4)
            ax.set_xticks(range(len(cats)), cats, rotation=30, ha="right", fontsize=7)
        ax.set_xlabel(k, fontsize=8)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    p = out / f"plot_{metric}.png"
    fig.savefig(p, dpi=80)
    pyplot.close(fig)
    return p


def write_plots(rows: Sequence[dict[str, str]], keys: Sequence[str], out: str | Path,
                executor: ProcessPoolExecutor | None = None) -> list[Path]:
    """``plot_<metric>.png`` for every metric (in ``executor``'s workers when given)."""
    out = Path(out)
    if executor is not None:
        futs = [executor.submit(_plot_metric, list(rows), list(keys), out, m) for m in METRICS]
        return [f.result() for f in futs]
    paths = []
    for metric in METRICS:
        paths.append(_plot_metric(rows, keys, out, metric))
    return paths


class _Bar:
    """Progress of ``total`` runs on stderr (a terminal only): ``label [####--] done/total unit``, an
    optional note, wall time and ETA."""

    def __init__(self, total: int, enabled: bool = True, label: str = "sweep", unit: str = "runs") -> None:
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.label, self.unit = label, unit
        self.enabled = enabled and sys.stderr.isatty()

    def step(self, note: str = "") -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / max(self.total, 1)
        wall = time.perf_counter() - self.t0
        eta = wall / self.done * (self.total - self.done)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        note = f"  {note}" if note else ""
        sys.stderr.write(f"\r{self.label} [{bar}] {self.done}/{self.total} {self.unit}{note}  {wall:6.1f} s  "
                         f"ETA {eta:6.1f} s")
        sys.stderr.flush()
        if self.done == self.total:
            sys.stderr.write("\n")


def warm_up_for_fork() -> None:
    """Load the compiled kernels before forking workers (process pools on Linux) so they inherit
    them instead of each loading them again at the same time; nothing on other start methods."""
    if multiprocessing.get_start_method() != "fork":
        return
    try:
        warm_up()
    except Exception:  # noqa: BLE001 - only an optimisation: the workers load them then
        pass


def run_sweep(spec: SweepSpec | str | Path, out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Run every run of ``spec`` not yet in ``out/results.csv``; write plots and best.json.

    Returns {"executed": n, "skipped": n, "rows": all rows (str values), "best": best.json content}.
    """
    spec = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / CSV_NAME
    cols = columns(spec)
    tasks = _pending(spec, out, csv_path, cols)
    bar = _Bar(len(tasks), progress)
    plotted = False
    new_file = not csv_path.is_file()
    with csv_path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        if new_file:
            w.writeheader()
            fh.flush()

        def record(row: dict[str, Any]) -> None:
            w.writerow({k: _cell(row.get(k, "")) for k in cols})
            fh.flush()
            bar.step()

        if tasks and scheduler:
            _run_on_dask(tasks, scheduler, record)
        elif tasks:   # the plots in the pool's workers too
            _run_on_pool(tasks, workers, record,
                         lambda ex: write_plots(read_rows(csv_path), spec.keys, out, executor=ex))
            plotted = True
    rows = read_rows(csv_path)
    if not plotted:
        write_plots(rows, spec.keys, out)
    best = best_runs(rows, spec.keys)
    (out / "best.json").write_text(json.dumps(best, indent=2) + "\n")
    return {"executed": len(tasks), "skipped": len(spec.runs) - len(tasks), "rows": rows, "best": best}


def _pending(spec: SweepSpec, out: Path, csv_path: Path, cols: list[str]) -> list[dict[str, Any]]:
    """The tasks of ``spec`` whose run is not in ``csv_path`` yet (each distinct setting once)."""
    existing = read_rows(csv_path)
    if existing and list(existing[0].keys()) != cols:
        raise ValueError(f"{csv_path}: columns {list(existing[0].keys())} differ from this spec's {cols}; "
                         "use another --out")
    tasks, seen = [], {r["run_id"] for r in existing}
    for t in expand(spec, out):
        if t["run_id"] not in seen:   # duplicate settings (random sampling) run once
            seen.add(t["run_id"])
            tasks.append(t)
    return tasks


def _run_on_dask(tasks: list[dict[str, Any]], scheduler: str, record: Callable[[dict[str, Any]], None]) -> None:
    """Every task on the dask.distributed cluster at ``scheduler``; ``record`` each row as it arrives."""
    import distributed

    client = distributed.Client(scheduler)
    try:
        futs = [client.submit(execute_run, t, pure=False) for t in tasks]
        for f in distributed.as_completed(futs):
            record(f.result())
    finally:
        client.close()


def _run_on_pool(tasks: list[dict[str, Any]], workers: int | None, record: Callable[[dict[str, Any]], None],
                 then: Callable[[ProcessPoolExecutor | None], Any]) -> None:
    """Every task on a process pool (``workers``, default the cores); ``record`` each row as it arrives,
    then call ``then`` with the pool (None for one worker) before it shuts down."""
    n = workers or os.cpu_count() or 1
    warm_up_for_fork()
    with ProcessPoolExecutor(max_workers=min(n, len(tasks))) as ex:
        for f in cf_as_completed([ex.submit(execute_run, t) for t in tasks]):
            record(f.result())
        then(ex if n > 1 else None)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/sweep", description="Parameter sweep with the in-process engine")
    ap.add_argument("spec", help="sweep spec YAML (docs/design_tools.md)")
    ap.add_argument("--workers", type=int, default=None, help="parallel processes (default: number of cores)")
    ap.add_argument("--scheduler", default=None, help="dask.distributed scheduler address (e.g. tcp://host:8786)")
    ap.add_argument("--out", default=None, help="output directory (default: <spec dir>/out/<spec name>)")
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        ap.error(f"--workers: must be >= 1, got {a.workers}")
    out = Path(a.out) if a.out else Path(a.spec).resolve().parent / "out" / Path(a.spec).stem
    try:  # a bad spec (missing file, unknown key, motor, dotted path, job) is an input error: exit 2
        spec = load_spec(a.spec)
        for f in (spec.job, spec.robot):
            if not Path(f).is_file():
                raise ValueError(f"{a.spec}: {f}: not a file (missing, or a directory)")
    except (OSError, ValueError, KeyError, yaml.YAMLError) as exc:
        if isinstance(exc, OSError):
            msg = f"{exc.filename or a.spec}: cannot read: {exc.strerror or exc}"
        else:
            msg = str(exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
        print(f"error: {msg if msg.startswith(str(a.spec)) else f'{a.spec}: {msg}'}", file=sys.stderr)
        return 2
    res = run_sweep(spec, out, workers=a.workers, scheduler=a.scheduler)
    n_err = sum(r["status"] != "ok" for r in res["rows"])
    print(f"{res['executed']} runs executed, {res['skipped']} already in {out / CSV_NAME}, {n_err} failed")
    for metric, b in res["best"].items():
        print(f"best {metric:28s} {b['value']:.6g}  run {b['run_id']}  {b['params']}")
    print(out / "best.json")
    if n_err:
        print(f"error: {n_err} of {len(res['rows'])} runs failed (see the 'error' column of {out / CSV_NAME})",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
