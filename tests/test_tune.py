"""Automatic tuning (scara_design.tune, scripts/tune): the study finds a known constrained optimum,
runs in parallel and on a dask cluster, resumes without rerunning, and writes a robot overlay that
scripts/simulate --robot runs with."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import yaml
from scara_common.params import load_robot
from scara_design import sweep, tune

KP, SKP = "gains_si.position_kp_per_s[0]", "gains_si.speed_kp_A_s_per_rad[0]"
FIG8 = Path(__file__).resolve().parents[1] / "ros2_ws/src/scara_main/scara_main/jobs/fig8.yaml"


def model(task: dict) -> dict:
    """A known problem in place of a run: minimise (kp - 80)^2 / 400 + 4 (skp - 0.9)^2 + 0.05 subject
    to kp / 70 <= 1, i.e. the constrained optimum is kp = 70, skp = 0.9, value 0.3 (unconstrained:
    kp = 80, value 0.05). Logs each execution like a real run."""
    v = task["values"]
    with (Path(task["out"]) / sweep.LOG_NAME).open("a") as fh:
        fh.write(f"{task['run_id']} 0\n")
    row = {"run_id": task["run_id"], **v, **{m: 0.0 for m in sweep.METRICS}}
    row.update(settling_time_s=(v[KP] - 80) ** 2 / 400 + 4 * (v[SKP] - 0.9) ** 2 + 0.05,
               peak_capacity_ratio=v[KP] / 70, status="ok", error="", sim_time_s=1.0, wall_time_s=0.0)
    return row


def _spec(tmp_path: Path, trials: int, seed: int = 2, **extra) -> Path:
    d = {"job": str(FIG8), "trials": trials, "seed": seed, "startup_trials": 10,
         "params": {KP: {"uniform": [20, 120]}, SKP: {"log_uniform": [0.3, 3.0]}},
         "objective": {"minimize": "settling_time_s"}, "constraints": {"peak_capacity_ratio": {"max": 1.0}}, **extra}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def test_finds_the_known_constrained_optimum(tmp_path):
    found = {}
    for sampler in ("tpe", "random"):          # the same budget and seeds; random search is the yardstick
        for seed in (1, 3):
            d = tmp_path / f"{sampler}{seed}"
            d.mkdir()
            res = tune.run_study(_spec(d, 60, seed=seed, sampler=sampler), d / "out", workers=1, progress=False,
                                 evaluate=model)
            assert res["executed"] == 60 and res["best"]["feasible"] and res["best"]["trials"] == 60
            found[sampler, seed] = res["best"]
    for seed in (1, 3):
        b = found["tpe", seed]
        assert 68.0 <= b["params"][KP] <= 70.0           # at the constraint, not at the unconstrained 80
        assert abs(b["params"][SKP] - 0.9) < 0.1
        assert 0.3 <= b["value"] < 0.36                  # within 20 % of the optimum 0.3
    assert sum(found["tpe", s]["value"] for s in (1, 3)) < sum(found["random", s]["value"] for s in (1, 3)) - 0.1
    # the overlay carries the best values, the rest of the list from the base robot
    out, b = tmp_path / "tpe1" / "out", found["tpe", 1]
    p = load_robot(out / "best_robot.yaml")
    assert p.gains.position_kp == (b["params"][KP], 60.0, 60.0, 60.0) and p.gains.speed_kp[0] == b["params"][SKP]
    rows = list(csv.DictReader((out / "best_trials.csv").open()))
    vals = [float(r["objective"]) for r in rows]
    assert vals == sorted(vals) and vals[0] == pytest.approx(b["value"]) and len(rows) == tune.BEST_ROWS
    assert all(r["feasible"] == "True" for r in rows)
    assert (out / "convergence.png").read_bytes()[:4] == b"\x89PNG"


def test_parallel_study_resumes_without_rerunning(tmp_path):
    spec, out = _spec(tmp_path, 8), tmp_path / "out"
    first = tune.run_study(spec, out, workers=2, progress=False, evaluate=model)
    assert first["executed"] == 8
    again = tune.run_study(spec, out, workers=2, progress=False, evaluate=model)
    assert again["executed"] == 0                     # nothing left to do
    more = tune.run_study(spec, out, workers=2, trials=14, progress=False, evaluate=model)
    assert more["executed"] == 6
    rows = list(csv.DictReader((out / tune.TRIALS_CSV).open()))
    assert sorted(int(r["trial"]) for r in rows) == list(range(14))
    log = (out / sweep.LOG_NAME).read_text().split()[::2]
    assert len(log) == len(set(log)) == 14            # every trial executed once
    # another search on the same directory is refused
    with pytest.raises(ValueError, match="another search"):
        tune.run_study(_spec(tmp_path, 8, seed=9), out, workers=1, progress=False, evaluate=model)


def test_a_killed_driver_s_trials_are_asked_again_and_finished_runs_read_back(tmp_path):
    import optuna

    spec, out = _spec(tmp_path, 3), tmp_path / "out"
    tune.run_study(spec, out, workers=1, progress=False, evaluate=model)
    # a driver killed after asking two more trials: one of them had finished its run (its row is in the CSV)
    study = tune._open_study(tune.load_tune_spec(spec), out)
    t1, t2 = study.ask(), study.ask()
    values = tune._suggest(t1, tune.load_tune_spec(spec).params)
    tune._suggest(t2, tune.load_tune_spec(spec).params)
    task = tune._task(tune.load_tune_spec(spec), values, out)
    row = model(task)
    with (out / tune.TRIALS_CSV).open("a", newline="") as fh:
        csv.DictWriter(fh, fieldnames=tune.columns(tune.load_tune_spec(spec))).writerow(
            {k: sweep._cell(row.get(k, "")) for k in tune.columns(tune.load_tune_spec(spec))} | {"trial": 99})
    res = tune.run_study(spec, out, workers=1, trials=5, progress=False, evaluate=model)
    assert res["recovered"] == 2 and res["reused"] == 1 and res["executed"] == 1
    states = [t.state for t in study.get_trials()]
    assert states.count(optuna.trial.TrialState.FAIL) == 2 and states.count(optuna.trial.TrialState.COMPLETE) == 5


def test_dask_cluster_runs_the_trials(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        res = tune.run_study(_spec(tmp_path, 6), tmp_path / "out", scheduler=cluster.scheduler_address,
                             progress=False, evaluate=model)
    assert res["executed"] == 6 and res["best"]["feasible"]


@pytest.mark.parametrize("change, words", [
    ({"params": {"gains_si.nope[0]": {"uniform": [1, 2]}}}, "gains_si.nope"),
    ({"params": {KP: {"uniform": [5, 1]}}}, "params.gains_si.position_kp_per_s[0]: uniform: must be [lo, hi]"),
    ({"objective": {"minimize": "speed"}}, "objective: unknown metric 'speed'"),
    ({"constraints": {"faults": {"below": 0}}}, "constraints.faults: must be"),
    ({"trials": 0}, "trials: must be an integer >= 1"),
    ({"sampler": "cma"}, "sampler: must be 'tpe' or 'random'"),
])
def test_bad_specs_are_refused_with_the_field(tmp_path, change, words, capsys):
    d = yaml.safe_load(_spec(tmp_path, 4).read_text()) | change
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(d))
    assert tune.main([str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err and not (tmp_path / "o").exists()


TINY_JOB = """\
job: tiny
robot: null
points:
  p0: {joints: [0.0, 30.0, 10.0, 0.0]}
  p1: {joints: [3.0, 30.0, 10.0, 0.0]}
start: p0
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 0.0}
settle: 0.15
"""


def test_real_study_writes_an_overlay_and_a_job_that_simulate_runs(tmp_path, capsys):
    """Two real trials (gains and speed): the best trial's overlay and job reproduce its run."""
    from scara_bringup.cli import main as simulate

    (tmp_path / "tiny.yaml").write_text(TINY_JOB)
    spec = {"job": "tiny.yaml", "trials": 2, "seed": 1, "sampler": "random",
            "params": {KP: {"uniform": [40, 90]}, "speed_pct": {"choice": [50, 80]}},
            "objective": {"minimize": "max_following_error_pulses"},
            "constraints": {"faults": {"max": 0}, "settling_time_s": {"max": 0.15}}}
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    out = tmp_path / "out"
    assert tune.main([str(tmp_path / "spec.yaml"), "--workers", "2", "--out", str(out)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["feasible"] and best["files"] == ["best_robot.yaml", "best_job.yaml"]
    rows = {r["trial"]: r for r in csv.DictReader((out / tune.TRIALS_CSV).open())}
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows.values())
    assert best["value"] == min(float(r["max_following_error_pulses"]) for r in rows.values())
    assert "best: trial" in capsys.readouterr().out
    # the overlay: the tuned gain on the paper's robot; the job: the tuned speed on that overlay
    assert yaml.safe_load((out / "best_robot.yaml").read_text())["overlay_of"] is None
    assert load_robot(out / "best_robot.yaml").gains.position_kp[0] == best["params"][KP]
    job = yaml.safe_load((out / "best_job.yaml").read_text())
    assert job["robot"] == "best_robot.yaml" and job["motions"][0]["speed"] == best["params"]["speed_pct"]
    run = tmp_path / "sim"
    code = simulate([str(out / "best_job.yaml"), "--engine", "inprocess", "--pwm", "averaged", "--out", str(run),
                     "--robot", str(out / "best_robot.yaml"), "--no-report", "--no-progress"])
    assert code == 0
    s = json.loads((run / "summary.json").read_text())
    assert max(s["max_following_error_pulses"].values()) == best["value"]       # the best trial, reproduced
    assert load_robot(run / "robot.yaml").gains.position_kp[0] == best["params"][KP]   # merged, stands alone
    assert "overlay_of" not in yaml.safe_load((run / "robot.yaml").read_text())
    assert math.isfinite(best["metrics"]["settling_time_s"])
