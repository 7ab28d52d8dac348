"""Parameter sweeps (scara_design.sweep) and the motor catalog (scara_design.catalog)."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader
from scara_common import records
from scara_common.params import KGF_CM_TO_NM, RPM_TO_RAD_S, V_PER_KRPM_TO_V_S_PER_RAD, load_robot
from scara_design import catalog, sweep
from scara_design.summary import summarize_run
from scara_engine.compiled import run_compiled
from scara_main import jobs_dir
from scara_main.controller import MainController
from scara_main.job import load_job
from scara_main.planner import Plan
from testkit import TINY_JOB


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sweep")
    (d / "tiny.yaml").write_text(TINY_JOB)
    spec = {
        "job": "tiny.yaml",
        "mode": "averaged",
        "grid": {"gains_si.speed_kp_A_s_per_rad[0]": [0.6, 1.0], "motor.A": ["paper_A_200W", "alt_400W"]},
    }
    (d / "spec.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return d / "spec.yaml"


def _log(out: Path) -> list[str]:
    return [line.split()[0] for line in (out / sweep.LOG_NAME).read_text().splitlines()]


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with (out / sweep.CSV_NAME).open(newline="") as fh:
        return {r["run_id"]: r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def first_sweep(spec_path):
    """The 4-run sweep on 2 workers. Each run first waits (in its worker) until a second run has
    started too: the runs must overlap, however slow the loaded machine starts the workers (with a
    single worker the barrier times out and the rows say so)."""
    import multiprocessing

    import scara_engine.compiled as compiled

    parent, real = os.getpid(), compiled.run_compiled
    together = multiprocessing.get_context("fork").Barrier(2, timeout=120)

    def paired(*a, **k):
        if os.getpid() != parent:   # a worker (the parent's warm-up run does not wait)
            together.wait()
        return real(*a, **k)

    out = spec_path.parent / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(compiled, "run_compiled", paired)     # inherited by the forked workers
        res = sweep.run_sweep(spec_path, out, workers=2, progress=False)
    return out, res


def test_sweep_csv_columns_and_rows(first_sweep, spec_path):
    out, res = first_sweep
    assert res["executed"] == 4 and res["skipped"] == 0
    with (out / sweep.CSV_NAME).open(newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["run_id", "gains_si.speed_kp_A_s_per_rad[0]", "motor.A", *sweep.METRICS, *sweep.STATUS_COLUMNS]
    rows = _rows(out)
    assert len(rows) == 4
    combos = {(r["gains_si.speed_kp_A_s_per_rad[0]"], r["motor.A"]) for r in rows.values()}
    assert combos == {("0.6", "paper_A_200W"), ("0.6", "alt_400W"), ("1.0", "paper_A_200W"), ("1.0", "alt_400W")}
    for rid, r in rows.items():
        assert r["status"] == "ok", r["error"]
        for m in ("final_tcp_error_mm", "max_following_error_pulses", "peak_torque_ratio", "rms_torque_ratio",
                  "energy_J"):
            assert math.isfinite(float(r[m])), m
        assert float(r["overshoot_pct"]) >= 0.0 and float(r["faults"]) == 0.0
        assert float(r["peak_torque_ratio"]) >= float(r["rms_torque_ratio"]) > 0.0
        assert float(r["energy_J"]) > 0.0      # the arm is accelerated from rest: net energy drawn
        # the run's robot file really carries the swept values
        p = load_robot(out / "runs" / rid / "robot.yaml")
        assert p.gains.speed_kp[0] == float(r["gains_si.speed_kp_A_s_per_rad[0]"])
        want_kt = {"paper_A_200W": 1.21, "alt_400W": 1.30}[r["motor.A"]] * KGF_CM_TO_NM
        assert p.motors[0].kt_Nm_per_A == pytest.approx(want_kt)
    # a bigger A motor (2x rated torque) halves the torque ratio at the same gains
    by = {(r["gains_si.speed_kp_A_s_per_rad[0]"], r["motor.A"]): r for r in rows.values()}
    assert float(by["0.6", "alt_400W"]["peak_torque_ratio"]) < float(by["0.6", "paper_A_200W"]["peak_torque_ratio"])
    # ran in parallel (the fixture's barrier: two runs at once): two worker processes in the log
    pids = {line.split()[1] for line in (out / sweep.LOG_NAME).read_text().splitlines()}
    assert len(pids) == 2 and str(os.getpid()) not in pids
    for rid in rows:                              # keep_bags defaults to false: only the run's files stay
        assert not (out / "runs" / rid / "bag").exists() and (out / "runs" / rid / "summary.json").is_file()
    for m in sweep.METRICS:
        assert (out / f"plot_{m}.png").read_bytes()[:4] == b"\x89PNG"
    best = res["best"]
    assert best["energy_J"]["value"] == min(float(r["energy_J"]) for r in rows.values())


@pytest.mark.parametrize("mode", ["averaged", "switched"])
def test_observation_bag_gives_the_full_bags_numbers(tmp_path, mode):
    """A sweep run records only OBSERVE_TOPICS (no 5 kHz topic); its summary and metrics are those of
    the full bag of the same run (the Fig. 8 job)."""
    p = load_robot()
    plan = Plan(p, load_job(jobs_dir() / "fig8.yaml", p))
    runs = {}
    for name, topics in (("full", None), ("observe", sweep.OBSERVE_TOPICS)):
        r = run_compiled(plan, out_dir=tmp_path / name, mode=mode, progress=False, topics=topics)
        runs[name] = (summarize_run(r), sweep.run_metrics(r.run_dir, p, plan))
        with Reader(r.bag) as reader:
            runs[name] += ({c.topic for c in reader.connections},)
    full, obs = runs["full"], runs["observe"]
    assert obs[2] == {*sweep.OBSERVE_TOPICS, records.TOPIC_DIAGNOSTICS, records.TOPIC_ROBOT_DESCRIPTION}
    assert records.TOPIC_SENSORS in full[2] and records.TOPIC_PWM in full[2]
    same = {k for k in full[0] if k not in ("bag", "wall_time_s", "real_time_factor", "message_counts")}
    assert {k: obs[0][k] for k in same} == {k: full[0][k] for k in same}
    assert full[0]["max_following_error_pulses"]["A"] > 0 and full[0]["end_tick"] == MainController(p, plan).end_tick
    assert {k: obs[0]["message_counts"][k] for k in obs[2]} == {k: full[0]["message_counts"][k] for k in obs[2]}
    assert obs[1] == full[1] and all(math.isfinite(v) for v in full[1].values())


def test_a_run_records_the_full_bag_only_when_kept(tmp_path, monkeypatch):
    """execute_run asks the engine for OBSERVE_TOPICS, or every topic (None) with keep_bags."""
    asked = []

    def engine(plan, run_dir, mode, topics=None):
        asked.append(topics)
        raise RuntimeError("stop here")

    monkeypatch.setattr(sweep, "_engine_run", engine)
    spec = sweep.RunSpec("s.yaml", str(jobs_dir() / "fig8.yaml"), str(sweep.DEFAULT_PATH), "averaged", 0.05, False)
    for keep in (False, True):
        (tmp_path / str(keep)).mkdir()
        row = sweep.execute_run(sweep.make_task(dataclasses.replace(spec, keep_bags=keep), {}, tmp_path / str(keep)))
        assert row["status"] == "error" and "stop here" in row["error"]
    assert asked == [sweep.OBSERVE_TOPICS, None]


def test_resume_runs_nothing_twice(first_sweep, spec_path):
    out, _ = first_sweep
    before = _log(out)
    assert sorted(before) == sorted(_rows(out))
    res = sweep.run_sweep(spec_path, out, workers=2, progress=False)
    assert res["executed"] == 0 and res["skipped"] == 4
    assert _log(out) == before
    # drop one row: exactly that run executes again and gives the same (deterministic) result
    rows = list(_rows(out).values())
    dropped = rows[1]
    with (out / sweep.CSV_NAME).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows([r for r in rows if r is not dropped])
    res = sweep.run_sweep(spec_path, out, workers=2, progress=False)
    assert res["executed"] == 1
    assert _log(out) == before + [dropped["run_id"]]
    again = _rows(out)[dropped["run_id"]]
    for m in sweep.METRICS:
        assert again[m] == dropped[m]


def test_dask_local_cluster_gives_same_rows(first_sweep, spec_path, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, _ = first_sweep
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        res = sweep.run_sweep(spec_path, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert res["executed"] == 4
    a, b = _rows(out), _rows(tmp_path / "dask")
    assert set(a) == set(b)
    for rid in a:
        for m in sweep.METRICS:
            assert a[rid][m] == b[rid][m], (rid, m)


def test_spec_errors(tmp_path):
    (tmp_path / "j.yaml").write_text(TINY_JOB)
    bad = {
        "typo key": {"job": "j.yaml", "grid": {"gains_si.speed_kp_typo[0]": [1.0]}},
        "motor": {"job": "j.yaml", "grid": {"motor.A": ["no_such_motor"]}},
        "axis": {"job": "j.yaml", "grid": {"motor.Q": ["paper_A_200W"]}},
        "both": {"job": "j.yaml", "grid": {"speed_pct": [50]}, "random": {"seed": 1, "count": 2, "params": {}}},
        "mode": {"job": "j.yaml", "mode": "fast", "grid": {"speed_pct": [50]}},
    }
    for name, spec in bad.items():
        p = tmp_path / f"{name.replace(' ', '_')}.yaml"
        p.write_text(yaml.safe_dump(spec))
        with pytest.raises((ValueError, KeyError)):
            sweep.load_spec(p)


def test_random_spec_is_seeded(tmp_path):
    (tmp_path / "j.yaml").write_text(TINY_JOB)
    spec = {"job": "j.yaml", "random": {"seed": 7, "count": 5, "params": {
        "speed_pct": {"uniform": [20, 80]}, "motor.W": ["paper_W_60W", "alt_30W"],
        "gains_si.position_kp_per_s[0]": {"log_uniform": [10, 100]}}}}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(spec))
    a, b = sweep.load_spec(tmp_path / "r.yaml"), sweep.load_spec(tmp_path / "r.yaml")
    assert a.runs == b.runs and len(a.runs) == 5
    for r in a.runs:
        assert 20 <= r["speed_pct"] <= 80 and 10 <= r["gains_si.position_kp_per_s[0]"] <= 100
        assert r["motor.W"] in ("paper_W_60W", "alt_30W")
    ids = [t["run_id"] for t in sweep.expand(a, tmp_path)]
    assert len(set(ids)) == len(ids)


def test_best_runs_prefers_fault_free():
    rows = [
        {"run_id": "a", "k": "1", "status": "ok", "faults": "1", **{m: "0.1" for m in sweep.METRICS[:-1]}},
        {"run_id": "b", "k": "2", "status": "ok", "faults": "0", **{m: "0.5" for m in sweep.METRICS[:-1]}},
        {"run_id": "c", "k": "3", "status": "error", "faults": "nan", **{m: "nan" for m in sweep.METRICS[:-1]}},
    ]
    best = sweep.best_runs(rows, ["k"])
    assert best["final_tcp_error_mm"]["run_id"] == "b"      # a is lower but faulted
    assert best["faults"]["run_id"] == "b"
    assert best["energy_J"] == {"run_id": "b", "value": 0.5, "params": {"k": "2"}}


def test_catalog_entries_are_consistent_and_paper_motors_reproduce_the_robot(tmp_path):
    cat = catalog.load_catalog()
    assert {"paper_A_200W", "paper_B_120W", "paper_Z_100W", "paper_W_60W"} <= set(cat)
    assert len(cat) >= 6
    for name, m in cat.items():
        t3, asm = m.table3, m.assumed
        kt = t3["torque_constant_kgfcm_per_A"] * KGF_CM_TO_NM
        kb = t3["voltage_constant_V_per_krpm"] * V_PER_KRPM_TO_V_S_PER_RAD
        assert kt == pytest.approx(kb, rel=0.01), name
        rated = t3["rated_output_W"] / (t3["rated_speed_rpm"] * RPM_TO_RAD_S)
        assert t3["rated_torque_kgfcm"] * KGF_CM_TO_NM == pytest.approx(rated, rel=0.03), name
        tau_mech = t3["armature_resistance_ohm"] * asm["motor_inertia_kgm2"] / (kt * kb)
        assert 0.5e-3 <= tau_mech <= 15e-3, name
        assert asm["current_limit_A"] < asm["current_adc_full_scale_A"], name
    paper = {"A": "paper_A_200W", "B": "paper_B_120W", "Z": "paper_Z_100W", "W": "paper_W_60W"}
    p = catalog.write_robot_file(tmp_path / "r.yaml", motors=paper)
    ref = load_robot()
    assert p.motors == ref.motors and p.drive == ref.drive
    p = catalog.write_robot_file(tmp_path / "r2.yaml", motors={"W": "alt_30W"},
                                 overrides={"gains_si.position_kp_per_s": [20.0, 20.0, 20.0, 20.0],
                                            "table3_motors.gear_ratio[3]": "1:20"})
    assert p.motors[3].kt_Nm_per_A == pytest.approx(0.42 * KGF_CM_TO_NM)
    assert p.motors[3].gear_ratio == 20.0 and p.gains.position_kp == (20.0,) * 4
    assert p.motors[:3] == ref.motors[:3]
    raw = catalog.load_raw()
    with pytest.raises(KeyError):
        catalog.set_dotted(raw, "gains_si.speed_kp_A_s_per_rad[4]", 1.0)
    with pytest.raises(ValueError):
        catalog.set_dotted(raw, "gains_si..x", 1.0)


def test_motor_swap_scales_the_protection_thresholds(tmp_path):
    """A new motor moves the overcurrent trip with its current limit (the file's 20/16 = 1.25 ratio,
    0.5 A grid) and the following-error limit with its encoder resolution; the file validates."""
    cat = catalog.load_catalog()
    base = catalog.load_raw()
    oc0, lim0 = base["protection"]["overcurrent_A"], base["assumed"]["current_limit_A"]
    fe0, ppr0 = base["protection"]["following_error_limit_counts"], base["table3_motors"]["encoder_resolution_ppr"]
    p = catalog.write_robot_file(tmp_path / "r.yaml", motors={"A": "alt_400W", "W": "alt_30W"}, catalog=cat)
    for i, name in ((0, "alt_400W"), (3, "alt_30W")):
        m = cat[name]
        lim = m.assumed["current_limit_A"]
        want = round(oc0[i] / lim0[i] * lim * 2) / 2
        if not want < m.assumed["current_adc_full_scale_A"]:
            want = (lim + m.assumed["current_adc_full_scale_A"]) / 2
        assert p.protection.overcurrent_A[i] == pytest.approx(want)
        assert p.protection.following_error_limit_counts[i] == math.ceil(
            fe0[i] * m.table3["encoder_resolution_ppr"] / ppr0[i])
    assert p.protection.overcurrent_A[1:3] == tuple(oc0[1:3])          # untouched axes keep theirs
    assert p.protection.thermal_time_constant_s == tuple(base["protection"]["thermal_time_constant_s"])
