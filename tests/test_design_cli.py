"""Success paths of ``scripts/report``, ``scripts/size`` and ``scripts/sweep`` through the command line
(exit codes, outputs), and the sweep metrics ``settling_time_s``, ``overshoot_pct``, ``energy_J`` (and the
torque ratios) of :func:`scara_design.sweep.run_metrics` against values derived by hand on a small case.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from scara_common import msgfields as wire
from scara_common.params import DEFAULT_PATH, load_robot
from scara_common.records import PwmSchedule, Setpoint
from scara_common.timebase import TICK_NS
from scara_design import report, sizing, sweep
from scara_design.rundata import fk_xy
from scara_engine.inprocess import run_inprocess
from scara_main.job import load_job
from scara_main.planner import Plan
from scara_record.bag import BagWriter
from testkit import TINY_JOB

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
FIG8 = ROOT / "ros2_ws" / "src" / "scara_main" / "scara_main" / "jobs" / "fig8.yaml"
TICK_S = TICK_NS * 1e-9


def _script(name: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(SCRIPTS / name), *args], capture_output=True, text=True, timeout=300, cwd=cwd,
                          env=dict(os.environ))


# ------------------------------------------------------------------ scripts/report


def test_report_command_writes_the_report_of_a_run(tmp_path):
    job = tmp_path / "tiny.yaml"
    job.write_text(TINY_JOB)
    run_dir = tmp_path / "run"
    from scara_design.summary import summarize_run

    summarize_run(run_inprocess(job, out_dir=run_dir, mode="averaged", progress=False))
    assert report.load_run(run_dir).params.source == str(run_dir / "robot.yaml")   # the run's own, by default
    other = tmp_path / "other.yaml"       # --robot overrides it: a following-error limit of 4321 counts on A
    other.write_text(re.sub(r"following_error_limit_counts: \[\s*\d+,", "following_error_limit_counts: [4321,",
                            DEFAULT_PATH.read_text(), count=1))
    r = _script("report", str(run_dir), "--robot", str(other))
    assert r.returncode == 0, r.stderr
    index = run_dir / "report" / "index.html"
    assert r.stdout.strip() == str(index)
    html = index.read_text()
    assert html.count("data:image/png;base64,") == len(report.PLOTS)
    rows = json.loads((run_dir / "report" / "verdicts.json").read_text())["rows"]
    fe = next(row for row in rows if row["name"] == "following error")
    assert fe["axes"]["A"]["limit"] == 4321.0                # the verdicts were judged on the --robot file
    for name in report.PLOTS:
        assert (run_dir / "report" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


# ------------------------------------------------------------------ scripts/size


def test_size_command_writes_the_sizing_of_the_job(tmp_path):
    out = tmp_path / "sizing"
    r = _script("size", str(FIG8), "--payload", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    want = sizing.size_job(FIG8, 2.0)
    got = json.loads((out / "sizing.json").read_text())
    assert [a["axis"] for a in got["axes"]] == ["A", "B", "Z", "W"]
    for a, w in zip(got["axes"], want.axes, strict=True):
        assert a["peak_torque_Nm"] == pytest.approx(w.peak_torque_Nm, rel=1e-12)
        assert a["rms_torque_Nm"] == pytest.approx(w.rms_torque_Nm, rel=1e-12) and a["verdict"] == w.verdict
    assert want.axes[0].peak_torque_Nm > sizing.size_job(FIG8, 0.0).axes[0].peak_torque_Nm   # --payload arrived
    with (out / "sizing.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r_["peak_torque_Nm"]) for r_ in rows] == pytest.approx([a["peak_torque_Nm"] for a in got["axes"]])
    for f in ("sizing.png", "gear_scan.png"):
        assert (out / f).read_bytes()[:4] == b"\x89PNG"
    assert "verdict" in r.stdout and str(out / "sizing.json") in r.stdout


# ------------------------------------------------------------------ scripts/sweep


def test_sweep_command_keeps_bags_and_writes_best_json(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_JOB)
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"job": "tiny.yaml", "mode": "averaged", "keep_bags": True,
                                    "grid": {"gains_si.speed_kp_A_s_per_rad[0]": [0.6, 1.0]}}))
    out = tmp_path / "out"
    r = _script("sweep", str(spec), "--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("2 runs executed, 0 already in") and str(out / "best.json") in r.stdout
    rows = sweep.read_rows(out / sweep.CSV_NAME)
    assert len(rows) == 2 and all(x["status"] == "ok" for x in rows)
    for x in rows:                                    # keep_bags: each run's bag stays, readable by the report
        run = report.load_run(out / "runs" / x["run_id"])
        assert len(run.t_joint) > 0
    best = json.loads((out / "best.json").read_text())
    assert best == sweep.best_runs(rows, ["gains_si.speed_kp_A_s_per_rad[0]"])
    for metric in sweep.METRICS:
        finite = [x for x in rows if math.isfinite(float(x[metric]))]
        if finite:
            b = min(finite, key=lambda x: float(x[metric]))
            assert best[metric]["value"] == float(b[metric])
            assert f"best {metric}" in r.stdout
    # run again: nothing to do, exit 0
    r = _script("sweep", str(spec), "--workers", "1", "--out", str(out))
    assert r.returncode == 0 and r.stdout.startswith("0 runs executed, 2 already in")


# ------------------------------------------------------------------ sweep metrics by hand


def test_sweep_metrics_hand_derived(tmp_path):
    """A synthetic run of the tiny job: q = plan, except A lags 0.5 mrad while moving and overshoots the
    target by D = 0.1 mrad for the first 10 ms after the motion end; A motor torque 0.5 N m, B 0.2 N m;
    each 0.2 ms PWM period drives A at +DCV for 50 us and B at -DCV for 100 us.

    settling_time_s: the TCP error of a pure A offset D is 2 r sin(D / 2), r = |(x, y)| of the tool
    (66 um > the 50 um band): it leaves the band after the last offset sample, so settling = that
    sample's stamp + 1 ms - t_end. overshoot_pct = D / |q1 - q0| * 100 (the lag is below the target).
    energy_J = (R_A I_A^2 + K_b,A w_A I_A + R_B I_B^2 + K_b,B w_B I_B) T over the motor samples' span T, with
    I_A = 0.5 / Kt_A, w_A = 10 rad/s, I_B = 0.2 / Kt_B, w_B = -40 rad/s (B's back-EMF term regenerates:
    negative); the currents are constant, so no L_a term. Torque ratios: the torques / rated.
    """
    p = load_robot()
    job = tmp_path / "tiny.yaml"
    job.write_text(TINY_JOB)
    plan = Plan(p, load_job(job, p))
    start, end_move, _ = plan.segment_bounds()[-1]
    t_end = end_move * TICK_S
    n_ticks = end_move + 500
    lag, over = 5e-4, 1e-4
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    offsets: list[float] = []
    with BagWriter(run_dir / "bag") as bw:
        for k in range(n_ticks + 1):
            t = k * TICK_S
            if k % 80 == 0:
                q_des, qd_des, _ = plan.sample(t)
                bw.write(wire.encode_desired(Setpoint(k, (0, 0, 0, 0), 0.0, tuple(q_des), tuple(qd_des))))
            if k % 5 == 0:
                q, qd, _ = plan.sample(t)
                q = q.copy()
                if k < end_move:
                    q[0] -= lag if k > start else 0.0
                elif t < t_end + 0.01:
                    q[0] += over
                    offsets.append(t)
                bw.write(wire.encode_joint_states(k, q, qd, (0.0,) * 4))
                bw.write(wire.encode_motor_states(k, (0.0,) * 4, (10.0, -40.0, 0.0, 0.0), (0.5, 0.2, 0.0, 0.0)))
            bw.write(wire.encode_pwm(PwmSchedule(k, (0, 50_000, 100_000), ((1, -1, 0, 0), (0, -1, 0, 0), (0, 0, 0, 0)),
                                                 (0.25, -0.5, 0.0, 0.0))))
    (run_dir / "summary.json").write_text(json.dumps({"final_tcp_error_mm": 0.001, "faults": [],
                                                      "max_following_error_pulses": {"A": 7, "B": 3, "Z": 0,
                                                                                     "W": 0}}))
    m = sweep.run_metrics(run_dir, p, plan, band_mm=0.05)

    q1 = plan.sample(t_end)[0]
    r_tool = float(np.hypot(*fk_xy(p, q1[None, :])[0]))
    assert 2 * r_tool * math.sin(over / 2) * 1e3 > 0.05        # the overshoot is outside the band
    assert m["settling_time_s"] == pytest.approx(offsets[-1] + 1e-3 - t_end, abs=1e-12)
    dq = abs(q1[0] - plan.q_start[0])
    assert m["overshoot_pct"] == pytest.approx(over / dq * 100, rel=1e-9)
    kt, r, kb = (p.motor_array(a) for a in ("kt_Nm_per_A", "resistance_ohm", "kb_V_s_per_rad"))
    i_a, i_b = 0.5 / kt[0], 0.2 / kt[1]
    power = r[0] * i_a**2 + kb[0] * 10.0 * i_a + r[1] * i_b**2 + kb[1] * -40.0 * i_b
    assert kb[1] * -40.0 * i_b < 0.0                               # the regenerating term counts negative
    span = (n_ticks // 5) * 5 * TICK_S                              # first to last motor sample
    assert m["energy_J"] == pytest.approx(power * span, rel=1e-9)
    rated = p.motor_array("rated_torque_Nm")
    assert m["peak_torque_ratio"] == pytest.approx(max(0.5 / rated[0], 0.2 / rated[1]), rel=1e-12)
    assert m["rms_torque_ratio"] == pytest.approx(max(0.5 / rated[0], 0.2 / rated[1]), rel=1e-12)
    assert m["final_tcp_error_mm"] == 0.001 and m["max_following_error_pulses"] == 7.0 and m["faults"] == 0.0
