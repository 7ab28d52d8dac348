"""Automatic tuning: ``scripts/tune SPEC.yaml [--workers N] [--scheduler ADDRESS] [--trials N] [--out DIR]``.

An Optuna study (TPE sampler with constraints, seeded) searches gains and trajectory parameters
for one objective metric under constraints on others. Every trial is one run of the sweep
machinery (:func:`scara_design.sweep.execute_run`: its own validated robot file, the in-process
engine, the metrics of :data:`scara_design.sweep.METRICS`), in parallel on a process pool
(``--workers``, default = cores) or a dask.distributed cluster (``--scheduler``), the driver
asking the study for a new trial whenever a run finishes (ask/tell; TPE's constant liar keeps
parallel trials apart).

Spec (paths relative to the spec file)::

    job: ../ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml
    robot: null                  # base robot file (null = the paper's SCARA)
    mode: averaged               # averaged | switched PWM
    settle_band_mm: 0.05
    trials: 40                   # finished trials wanted (a rerun continues up to it; --trials overrides)
    seed: 1
    sampler: tpe                 # tpe | random
    startup_trials: 10           # random trials before TPE models the results
    params:                      # the sweep's keys; {uniform|log_uniform|int_uniform: [lo, hi]},
      gains_si.position_kp_per_s[0]: {log_uniform: [30, 150]}   # {choice: [...]} or a list
    objective: {minimize: settling_time_s}      # or {maximize: metric}
    constraints:                 # metric: {max: x} and/or {min: x}; a run that errors fails the trial
      peak_capacity_ratio: {max: 1.0}
      faults: {max: 0}

A constraint value is ``metric - max`` (``min - metric``), feasible when <= 0; a metric that is
NaN (e.g. ``settling_time_s`` of a run that never enters the band) counts as violated by
:data:`UNDEFINED`, and an undefined objective is +inf (minimise) / -inf (maximise).

Output in ``--out`` (default ``<spec dir>/out/<spec name>/``): ``study.journal`` (the Optuna
journal: a rerun on the same directory resumes; trials of a killed driver are asked again with
the same parameters and a finished run is not repeated: its row is read back from ``trials.csv``),
``trials.csv`` (one row per finished trial), ``runs/<run_id>/`` (as a sweep's),
``best.json``, ``best_trials.csv`` (the :data:`BEST_ROWS` best feasible trials),
``best_robot.yaml`` (a robot-file overlay of the best trial: ``scripts/simulate --robot``),
``best_job.yaml`` when trajectory keys are tuned (the job with them, on ``best_robot.yaml``) and
``convergence.png``.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from scara_common import inputfile
from scara_common.inputfile import InputError
from scara_common.params import DEFAULT_PATH, load_robot

from scara_design import sweep
from scara_design.catalog import apply_motor, load_catalog, load_raw, set_dotted
from scara_design.figures import plt
from scara_design.summary import strict_json

__all__ = ["TuneSpec", "load_tune_spec", "violations", "run_study", "write_overlay", "main", "UNDEFINED"]

UNDEFINED = 1e6          # constraint violation of a NaN metric
BEST_ROWS = 10
STUDY_NAME = "tune"
JOURNAL = "study.journal"
TRIALS_CSV = "trials.csv"
_KEYS = {"job", "robot", "mode", "settle_band_mm", "keep_bags", "trials", "seed", "sampler", "startup_trials",
         "params", "objective", "constraints"}
_DISTS = ("uniform", "log_uniform", "int_uniform", "choice")


@dataclass(frozen=True)
class TuneSpec(sweep.RunSpec):
    """A parsed tuning spec (see the module docstring)."""

    trials: int
    seed: int
    sampler: str
    startup_trials: int
    params: dict[str, Any]                              # key -> (kind, arg)
    objective: str
    direction: str                                      # "minimize" | "maximize"
    constraints: dict[str, tuple[float | None, float | None]]   # metric -> (min, max)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.params)

    def metrics_needed(self) -> tuple[str, ...]:
        """The metrics this study reads (objective, constraints): what a run must record (docs)."""
        return tuple(sorted({self.objective, *self.constraints}))


def _dist(path: Path, key: str, d: Any) -> tuple[str, Any]:
    where = f"{path}: params.{key}"
    if isinstance(d, list):
        d = {"choice": d}
    if not isinstance(d, dict) or len(d) != 1 or next(iter(d)) not in _DISTS:
        raise ValueError(f"{where}: expected a list (choice) or one of {{uniform|log_uniform|int_uniform: [lo, hi]}}, "
                         f"{{choice: [...]}}, got {d!r}")
    (kind, arg), = d.items()
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise ValueError(f"{where}: choice: must be a non-empty list")
        return kind, list(arg)
    if (not isinstance(arg, list) or len(arg) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                             and math.isfinite(x) for x in arg) or not arg[0] < arg[1]):
        raise ValueError(f"{where}: {kind}: must be [lo, hi] with finite lo < hi, got {arg!r}")
    if kind == "log_uniform" and arg[0] <= 0:
        raise ValueError(f"{where}: log_uniform: lo must be > 0, got {arg[0]}")
    if kind == "int_uniform" and not all(float(x).is_integer() for x in arg):
        raise ValueError(f"{where}: int_uniform: bounds must be integers, got {arg!r}")
    return kind, [float(arg[0]), float(arg[1])] if kind != "int_uniform" else [int(arg[0]), int(arg[1])]


def load_tune_spec(path: str | Path) -> TuneSpec:
    """Parse and check a tuning spec; ``ValueError`` naming the file and field on a bad one."""
    path = Path(path)
    doc = inputfile.load(path)   # UTF-8, duplicate keys, aliases, exponent numbers: InputError with the line
    d = doc.data
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a tuning spec must be a mapping")
    if unknown := sorted(set(d) - _KEYS):
        raise ValueError(f"{path}: unknown keys {unknown} (expected {sorted(_KEYS)})")
    for k in ("job", "params", "objective"):
        if k not in d:
            raise ValueError(f"{path}: {k}: missing")
    job = sweep.spec_path(doc, d, "job", required=True)
    robot = sweep.spec_path(doc, d, "robot", required=False) or str(DEFAULT_PATH)
    mode, band, keep_bags = sweep.run_options(doc, d)
    if not isinstance(d["params"], dict) or not d["params"]:
        raise ValueError(f"{path}: params: must map parameter -> distribution")
    params = {str(k): _dist(path, str(k), v) for k, v in d["params"].items()}
    obj = d["objective"]
    if not isinstance(obj, dict) or len(obj) != 1 or next(iter(obj)) not in ("minimize", "maximize"):
        raise ValueError(f"{path}: objective: must be {{minimize: metric}} or {{maximize: metric}}, got {obj!r}")
    (direction, objective), = obj.items()
    if objective not in sweep.METRICS:
        raise ValueError(f"{path}: objective: unknown metric {objective!r} (one of {list(sweep.METRICS)})")
    cons: dict[str, tuple[float | None, float | None]] = {}
    for m, c in (d.get("constraints") or {}).items():
        if m not in sweep.METRICS:
            raise ValueError(f"{path}: constraints.{m}: unknown metric (one of {list(sweep.METRICS)})")
        if not isinstance(c, dict) or not c or set(c) - {"min", "max"} or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in c.values()):
            raise ValueError(f"{path}: constraints.{m}: must be {{max: x}} and/or {{min: x}} with finite numbers")
        cons[m] = (c.get("min"), c.get("max"))
    ints = {}
    for k, default, lo in (("trials", 20, 1), ("seed", 0, 0), ("startup_trials", 10, 0)):
        v = d.get(k, default)
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise ValueError(f"{path}: {k}: must be an integer >= {lo}, got {v!r}")
        ints[k] = v
    sampler = d.get("sampler", "tpe")
    if sampler not in ("tpe", "random"):
        raise ValueError(f"{path}: sampler: must be 'tpe' or 'random', got {sampler!r}")
    raw, catalog = load_raw(robot), load_catalog()
    for k, (kind, arg) in params.items():
        sweep._check_key(k, raw, catalog, arg if kind == "choice" else [])
    return TuneSpec(str(path), job, robot, mode, band, keep_bags, ints["trials"], ints["seed"],
                    sampler, ints["startup_trials"], params, objective, direction, cons)


def _digest(spec: TuneSpec) -> str:
    """Identity of the search (files, options, space, objective, constraints; not the trial count)."""
    key = {"job": sweep._digest(spec.job), "robot": sweep._digest(spec.robot), "mode": spec.mode,
           "band": spec.settle_band_mm, "params": spec.params, "objective": [spec.direction, spec.objective],
           "constraints": spec.constraints, "sampler": spec.sampler, "seed": spec.seed,
           "startup": spec.startup_trials}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- trials


def _suggest(trial, params: dict[str, Any]) -> dict[str, Any]:
    values = {}
    for k, (kind, arg) in params.items():
        if kind == "uniform":
            values[k] = trial.suggest_float(k, arg[0], arg[1])
        elif kind == "log_uniform":
            values[k] = trial.suggest_float(k, arg[0], arg[1], log=True)
        elif kind == "int_uniform":
            values[k] = trial.suggest_int(k, arg[0], arg[1])
        else:   # Optuna's choices are scalars: lists go in as JSON text
            enc = [json.dumps(c) if isinstance(c, (list, dict)) else c for c in arg]
            pick = trial.suggest_categorical(k, enc)
            values[k] = arg[enc.index(pick)]
    return values


def violations(spec: TuneSpec, row: dict[str, Any]) -> dict[str, float]:
    """Constraint values of a result row (feasible when <= 0; NaN metric -> :data:`UNDEFINED`)."""
    out = {}
    for m, (lo, hi) in spec.constraints.items():
        v = sweep._num(row.get(m))
        if not math.isfinite(v):
            out[m] = UNDEFINED
            continue
        out[m] = max(v - hi if hi is not None else -math.inf, lo - v if lo is not None else -math.inf)
    return out


def _objective(spec: TuneSpec, row: dict[str, Any]) -> float:
    v = sweep._num(row.get(spec.objective))
    if math.isfinite(v):
        return v
    return math.inf if spec.direction == "minimize" else -math.inf


def _task(spec: TuneSpec, values: dict[str, Any], out: Path) -> dict[str, Any]:
    return {**sweep.make_task(spec, values, out), "metrics": list(spec.metrics_needed())}


def columns(spec: TuneSpec) -> list[str]:
    return ["trial", "run_id", *spec.keys, *sweep.METRICS, "objective", "feasible", "violation",
            *sweep.STATUS_COLUMNS]


# --------------------------------------------------------------------------- executors


class _Pool:
    """Process pool or dask client behind one submit / wait-for-first interface."""

    def __init__(self, workers: int | None, scheduler: str | None, warm: bool) -> None:
        self.client = self.ex = None
        if scheduler:
            import distributed

            self.client = distributed.Client(scheduler)
            self.slots = max(1, sum(self.client.nthreads().values()))
        else:
            self.slots = workers or os.cpu_count() or 1
            if warm:
                sweep.warm_up_for_fork()
            self.ex = ProcessPoolExecutor(max_workers=self.slots)

    def submit(self, fn: Callable[..., Any], task: dict[str, Any]) -> Any:
        if self.client is not None:
            return self.client.submit(fn, task, pure=False)
        return self.ex.submit(fn, task)

    def wait_first(self, futs: Sequence[Any]) -> set[Any]:
        if self.client is not None:
            import distributed

            return set(distributed.wait(list(futs), return_when="FIRST_COMPLETED").done)
        return set(wait(list(futs), return_when=FIRST_COMPLETED).done)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.ex is not None:
            self.ex.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- the study


def _open_study(spec: TuneSpec, out: Path):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(out / JOURNAL)))
    kw = {"storage": storage, "study_name": STUDY_NAME, "direction": spec.direction, "load_if_exists": True}
    # a resumed driver draws from seed + trials so far: a fresh copy of the seed's stream would
    # propose the first driver's random trials again
    seed = spec.seed + len(optuna.create_study(**kw).get_trials(deepcopy=False))
    if spec.sampler == "tpe":
        sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=spec.startup_trials, multivariate=True,
                                             constant_liar=True)
    else:
        sampler = optuna.samplers.RandomSampler(seed=seed)
    study = optuna.create_study(sampler=sampler, **kw)
    have = study.user_attrs.get("spec_digest")
    if have is None:
        study.set_user_attr("spec_digest", _digest(spec))
    elif have != _digest(spec):
        raise ValueError(f"{out}: holds a study of another search (job, robot, space, objective or constraints "
                         "changed); use another --out")
    return study


def _finished(study) -> list[Any]:
    """Trials that count: complete ones and those whose run failed (not those of a killed driver)."""
    from optuna.trial import TrialState

    return [t for t in study.get_trials(deepcopy=False)
            if t.state == TrialState.COMPLETE or (t.state == TrialState.FAIL and "error" in t.user_attrs)]


def _recover(study) -> int:
    """Trials left RUNNING by a killed driver: fail them and ask their parameters again first."""
    from optuna.trial import TrialState

    stale = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.RUNNING]
    for t in stale:
        study.enqueue_trial(t.params, skip_if_exists=False)
        study.tell(t.number, state=TrialState.FAIL)
    return len(stale)


def _is_feasible(t) -> bool:
    return all(v <= 0 for v in t.constraints.values())


def best_trial(study, direction: str):
    """The best finished trial: feasible first, then by objective; the least violating if none is feasible."""
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    if not done:
        return None
    sign = 1.0 if direction == "minimize" else -1.0
    feas = [t for t in done if _is_feasible(t)]
    if feas:
        return min(feas, key=lambda t: (sign * t.value, t.number))
    return min(done, key=lambda t: (sum(max(0.0, v) for v in t.constraints.values()), sign * t.value, t.number))


def run_study(spec: TuneSpec | str | Path, out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, trials: int | None = None, progress: bool = True,
              evaluate: Callable[[dict[str, Any]], dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run the study until ``trials`` (default: the spec's) trials have finished; write the outputs.

    ``evaluate(task) -> row`` runs one trial (default :func:`scara_design.sweep.execute_run`; tests
    pass a model function). Returns {"executed", "reused", "recovered", "best" (best.json content),
    "rows" (trials.csv rows)}.
    """
    spec = spec if isinstance(spec, TuneSpec) else load_tune_spec(spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = _open_study(spec, out)
    recovered = _recover(study)
    total = spec.trials if trials is None else int(trials)
    csv_path = out / TRIALS_CSV
    cols = columns(spec)
    rows = sweep.read_rows(csv_path)
    if rows and list(rows[0]) != cols:
        raise ValueError(f"{csv_path}: columns differ from this spec's; use another --out")
    cache = {r["run_id"]: r for r in rows if r.get("status") == "ok"}
    todo = max(0, total - len(_finished(study)))
    bar = sweep._Bar(todo, progress, "tune", "trials")
    best_value: float | None = None
    new_file = not csv_path.is_file()
    pool = _Pool(workers, scheduler, warm=evaluate is None) if todo else None
    executed = reused = 0
    try:
        with csv_path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            if new_file:
                w.writeheader()
                fh.flush()

            def finish(trial, task: dict[str, Any], row: dict[str, Any]) -> None:
                nonlocal best_value
                row = _tell(spec, study, trial, task, row)
                if row["feasible"] and (best_value is None or _better(spec.direction, row["objective"], best_value)):
                    best_value = row["objective"]
                w.writerow({k: sweep._cell(row.get(k, "")) for k in cols})
                fh.flush()
                shown = f"{best_value:.6g}" if best_value is not None and math.isfinite(best_value) else "-"
                bar.step(f"best {shown}")

            if pool is not None:
                executed, reused = _drive(spec, study, out, pool, evaluate or sweep.execute_run, todo, cache, finish)
    finally:
        if pool is not None:
            pool.close()
    rows = sweep.read_rows(csv_path)
    best = _write_outputs(spec, study, rows, out)
    return {"executed": executed, "reused": reused, "recovered": recovered, "best": best, "rows": rows}


def _drive(spec: TuneSpec, study, out: Path, pool: _Pool, fn: Callable[[dict[str, Any]], dict[str, Any]], todo: int,
           cache: dict[str, dict[str, str]], finish: Callable[[Any, dict[str, Any], dict[str, Any]], None]
           ) -> tuple[int, int]:
    """Ask ``todo`` trials, keeping every slot of ``pool`` busy, ``finish`` each as its run ends (a run
    already in ``cache``, of an interrupted study, is read back instead); (executed, reused)."""
    running: dict[Any, tuple[Any, dict[str, Any]]] = {}
    asked = executed = reused = 0
    while asked < todo or running:
        while asked < todo and len(running) < pool.slots:
            trial = study.ask()
            asked += 1
            task = _task(spec, _suggest(trial, spec.params), out)
            if task["run_id"] in cache:      # a finished run of an interrupted study: not run again
                finish(trial, task, dict(cache[task["run_id"]]))
                reused += 1
                continue
            running[pool.submit(fn, task)] = (trial, task)
        if not running:
            continue
        for f in pool.wait_first(list(running)):
            trial, task = running.pop(f)
            finish(trial, task, f.result())
            executed += 1
    return executed, reused


def _tell(spec: TuneSpec, study, trial, task: dict[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    """Tell ``study`` the result ``row`` of ``trial`` (its constraints, or a failure); the row for
    trials.csv with ``trial``, ``run_id``, ``objective``, ``feasible`` and ``violation``."""
    from optuna.trial import TrialState

    row = {**row, "trial": trial.number, "run_id": task["run_id"]}
    if row.get("status") == "ok":
        viol = violations(spec, row)
        value = _objective(spec, row)
        for m, v in viol.items():
            trial.set_constraint(m, v)
        worst = max(viol.values(), default=0.0)
        row.update(objective=value, feasible=worst <= 0, violation=max(0.0, worst))
        study.tell(trial, value)
    else:
        trial.set_user_attr("error", str(row.get("error", ""))[:500])
        row.update(objective=math.nan, feasible=False, violation=math.nan)
        study.tell(trial, state=TrialState.FAIL)
    return row


def _better(direction: str, value: float, than: float) -> bool:
    return value < than if direction == "minimize" else value > than


# --------------------------------------------------------------------------- outputs


def _diff(base: Any, new: Any) -> Any:
    """The parts of mapping ``new`` that differ from ``base`` (mappings recursed, other values whole)."""
    if isinstance(base, dict) and isinstance(new, dict):
        out = {}
        for k, v in new.items():
            if k not in base:
                out[k] = v
            elif v != base[k]:
                out[k] = _diff(base[k], v)
        return out
    return new


def write_overlay(path: str | Path, base_robot: str | Path, values: dict[str, Any]) -> dict[str, Any]:
    """Write a robot-file overlay of ``base_robot`` with the robot keys of ``values`` (dotted keys and
    ``motor.X``; trajectory keys are skipped) to ``path``; return the overlay mapping.

    The overlay holds every entry that differs from the base (a list of four whole), so a motor
    change brings its protection thresholds along; it is checked by loading it.
    """
    path = Path(path)
    _, motors, overrides = sweep._split(values)
    base = load_raw(base_robot)
    new = copy.deepcopy(base)
    if motors:
        cat = load_catalog()
        for axis, name in motors.items():
            apply_motor(new, axis, cat[name])
    for k, v in overrides.items():
        set_dotted(new, k, v)
    base_path = Path(base_robot).resolve()
    rel = None if base_path == DEFAULT_PATH.resolve() else os.path.relpath(base_path, path.resolve().parent)
    overlay = {"overlay_of": rel, **_diff(base, new)}
    path.parent.mkdir(parents=True, exist_ok=True)
    head = "# written by scripts/tune: the best trial's robot parameters (docs/design_tools.md)\n"
    path.write_text(head + yaml.safe_dump(overlay, sort_keys=False))
    load_robot(path)
    return overlay


def _write_job(path: Path, spec: TuneSpec, values: dict[str, Any], robot_name: str) -> None:
    """The spec's job with the tuned trajectory keys set in every motion, on ``robot_name``."""
    job_changes, _, _ = sweep._split(values)
    data = yaml.safe_load(Path(spec.job).read_text())
    names = {"speed_pct": "speed", "accel_pct": "accel", "payload_kg": "payload"}
    for m in data.get("motions", []):
        for k, v in job_changes.items():
            m[names[k]] = v
    data["robot"] = robot_name
    path.write_text(f"# written by scripts/tune from {Path(spec.job).name}: the best trial's trajectory\n"
                    + yaml.safe_dump(data, sort_keys=False))


def _plot(spec: TuneSpec, study, path: Path) -> None:
    from optuna.trial import TrialState

    pyplot = plt()
    trials = [t for t in study.get_trials(deepcopy=False) if t.state in (TrialState.COMPLETE, TrialState.FAIL)]
    fig, axs = pyplot.subplots(1 + len(spec.keys), 1, figsize=(9, 3.2 + 1.6 * len(spec.keys)), sharex=True,
                               squeeze=False)
    axs = axs[:, 0]
    fig.suptitle(f"{Path(spec.path).name}: {spec.direction} {spec.objective} ({len(trials)} trials)")
    ax = axs[0]
    sign = 1 if spec.direction == "minimize" else -1
    best, xs, ys = None, [], []
    for t in sorted(trials, key=lambda t: t.number):
        if t.state == TrialState.COMPLETE and _is_feasible(t) and math.isfinite(t.value):
            best = t.value if best is None or sign * t.value < sign * best else best
        if best is not None:
            xs.append(t.number)
            ys.append(best)
    feas = [t for t in trials if t.state == TrialState.COMPLETE and _is_feasible(t) and math.isfinite(t.value)]
    infeas = [t for t in trials if t.state == TrialState.COMPLETE and not _is_feasible(t) and math.isfinite(t.value)]
    ax.plot([t.number for t in feas], [t.value for t in feas], "o", ms=4, label="feasible trial")
    ax.plot([t.number for t in infeas], [t.value for t in infeas], "x", ms=5, color="0.5",
            label="violates a constraint")
    if xs:
        ax.step(xs, ys, where="post", color="tab:red", lw=1.5, label="best feasible so far")
    failed = [t.number for t in trials if t.state == TrialState.FAIL or not math.isfinite(t.value)]
    if failed:
        ax.plot(failed, [ax.get_ylim()[0]] * len(failed), "|", color="tab:red", ms=12,
                label="failed or undefined objective")
    vals = [t.value for t in feas + infeas]
    if vals and min(vals) > 0 and max(vals) / min(vals) > 30:
        ax.set_yscale("log")
    ax.set_ylabel(spec.objective)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    for ax, k in zip(axs[1:], spec.keys, strict=True):
        kind, arg = spec.params[k]
        done = [t for t in trials if k in t.params]
        ys = [_params_of(spec, t)[k] for t in done]
        if kind == "choice":   # the index of the choice
            ys = [next(i for i, c in enumerate(arg) if c == y) for y in ys]
            ax.set_yticks(range(len(arg)), [str(c)[:18] for c in arg], fontsize=6)
        ax.plot([t.number for t in done], ys, ".", ms=5)
        ax.set_ylabel(k, fontsize=7)
        if kind == "log_uniform":
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axs[-1].set_xlabel("trial")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    pyplot.close(fig)


def _write_outputs(spec: TuneSpec, study, rows: list[dict[str, str]], out: Path) -> dict[str, Any]:
    t = best_trial(study, spec.direction)
    by_trial = {int(r["trial"]): r for r in rows if r.get("trial", "").isdigit()}
    ranked = sorted((r for r in rows if r.get("status") == "ok" and r.get("feasible") == "True"),
                    key=lambda r: (1 if spec.direction == "minimize" else -1) * sweep._num(r["objective"]))
    with (out / "best_trials.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns(spec))
        w.writeheader()
        for r in ranked[:BEST_ROWS]:
            w.writerow(r)
    best: dict[str, Any] = {"objective": spec.objective, "direction": spec.direction,
                            "trials": len(_finished(study))}
    if t is not None:
        row = by_trial.get(t.number, {})
        values = _params_of(spec, t)
        write_overlay(out / "best_robot.yaml", spec.robot, values)
        files = ["best_robot.yaml"]
        if any(k in sweep.JOB_KEYS for k in values):
            _write_job(out / "best_job.yaml", spec, values, "best_robot.yaml")
            files.append("best_job.yaml")
        best.update(trial=t.number, value=t.value, feasible=_is_feasible(t), params=values,
                    constraints=dict(t.constraints), run_id=row.get("run_id"), files=files,
                    metrics={m: sweep._num(row.get(m)) for m in sweep.METRICS} if row else {})
    (out / "best.json").write_text(json.dumps(strict_json(best), indent=2) + "\n")
    _plot(spec, study, out / "convergence.png")
    return best


def _params_of(spec: TuneSpec, t) -> dict[str, Any]:
    """The spec values of a trial (JSON-encoded choices decoded)."""
    out = {}
    for k, (kind, arg) in spec.params.items():
        v = t.params[k]
        if kind == "choice":
            enc = [json.dumps(c) if isinstance(c, (list, dict)) else c for c in arg]
            v = arg[enc.index(v)]
        out[k] = v
    return out


def format_best(spec: TuneSpec, rows: list[dict[str, str]], n: int = BEST_ROWS) -> str:
    """The best feasible trials as a text table (objective, parameters, constraint metrics)."""
    ranked = sorted((r for r in rows if r.get("status") == "ok" and r.get("feasible") == "True"),
                    key=lambda r: (1 if spec.direction == "minimize" else -1) * sweep._num(r["objective"]))[:n]
    cols = ["trial", spec.objective, *spec.keys, *(m for m in spec.constraints if m != spec.objective)]
    heads = [c.split(".")[-1] for c in cols]
    cells = [[_short(r.get(c, "")) for c in cols] for r in ranked]
    widths = [max(len(h), *(len(row[j]) for row in cells)) if cells else len(h) for j, h in enumerate(heads)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(heads, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    return "\n".join(lines)


def _short(v: str) -> str:
    x = sweep._num(v)
    return f"{x:.5g}" if math.isfinite(x) and not v.isdigit() else str(v)


def main(argv: Sequence[str] | None = None) -> int:
    ap = inputfile.ArgumentParser(prog="scripts/tune", description="Automatic tuning with the in-process engine",
                                  epilog=inputfile.exit_status_help("1 no feasible trial"))
    ap.add_argument("spec", help="tuning spec YAML (docs/design_tools.md)")
    ap.add_argument("--workers", type=int, default=None, help="parallel processes (default: number of cores)")
    ap.add_argument("--scheduler", default=None, help="dask.distributed scheduler address (e.g. tcp://host:8786)")
    ap.add_argument("--trials", type=int, default=None, help="finished trials wanted (default: the spec's trials)")
    ap.add_argument("--out", default=None, help="output directory (default: <spec dir>/out/<spec name>)")
    a = ap.parse_args(argv)
    for opt in ("workers", "trials"):
        v = getattr(a, opt)
        if v is not None and v < 1:
            print(f"error: --{opt}: must be >= 1, got {v}", file=sys.stderr)
            return 2
    out = Path(a.out) if a.out else Path(a.spec).resolve().parent / "out" / Path(a.spec).stem
    try:   # the output location and the scheduler before anything is written
        inputfile.check_output_dir(a.out if a.out is not None else out, "--out")
        if a.scheduler is not None:
            sweep.check_scheduler(a.scheduler)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        spec = load_tune_spec(a.spec)
        for f in (spec.job, spec.robot):
            if not Path(f).is_file():
                raise ValueError(f"{a.spec}: {f}: not a file (missing, or a directory)")
        res = run_study(spec, out, workers=a.workers, scheduler=a.scheduler, trials=a.trials)
    except (OSError, ValueError, KeyError, yaml.YAMLError) as exc:
        if isinstance(exc, OSError):
            msg = f"{exc.filename or a.spec}: cannot read: {exc.strerror or exc}"
        else:
            msg = str(exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
        print(f"error: {msg if msg.startswith(str(a.spec)) or msg.startswith(str(out)) else f'{a.spec}: {msg}'}",
              file=sys.stderr)
        return 2
    n_err = sum(r.get("status") != "ok" for r in res["rows"])
    print(f"{res['executed']} trials run, {res['reused']} read back, {res['recovered']} recovered, "
          f"{n_err} failed; {res['best'].get('trials', 0)} finished in {out}")
    print(format_best(spec, res["rows"]))
    b = res["best"]
    if "trial" in b:
        state = "feasible" if b["feasible"] else "INFEASIBLE (no trial met every constraint)"
        print(f"best: trial {b['trial']} {spec.objective} = {b['value']:.6g} ({state}) {b['params']}")
        print(out / "best_robot.yaml")
    return 0 if "trial" in b and b["feasible"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
