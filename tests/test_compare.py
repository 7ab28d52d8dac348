"""Run comparison (scara_design.compare, scripts/report RUN --compare OTHER): the table repeats each
run's own numbers and their differences, the overlays and the page are written."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scara_common.params import load_robot
from scara_design import compare, report, rundata

JOB = """\
job: cmp
points:
  p0: {joints: [0.0, 30.0, 10.0, 0.0]}
  p1: {joints: [6.0, 30.0, 10.0, 0.0]}
start: p0
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 0.0}
settle: 0.2
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    """The same move with the paper-derived position gain (60 /s) and half of it (an overlay)."""
    from scara_design.summary import summarize_run
    from scara_engine.inprocess import run_inprocess

    d = tmp_path_factory.mktemp("cmp")
    (d / "cmp.yaml").write_text(JOB)
    (d / "slow.yaml").write_text(yaml.safe_dump({"overlay_of": None,
                                                 "gains_si": {"position_kp_per_s": [30, 30, 30, 30]}}))
    out = []
    for name, robot in (("kp60", None), ("kp30", d / "slow.yaml")):
        params = None if robot is None else load_robot(robot)
        res = run_inprocess(d / "cmp.yaml", params=params, robot_file=robot, out_dir=d / name, mode="averaged",
                            progress=False)
        summarize_run(res)
        out.append(d / name)
    return out[0], out[1]


def test_compare_tabulates_each_runs_numbers_and_differences(runs):
    from scara_design.sweep import run_metrics
    from scara_design.traces import current_ripple, load_traces

    a, b = runs
    index = compare.write_compare(a, [b])
    out = a / "report" / "compare"
    assert index == out / "index.html"
    data = json.loads((out / "compare.json").read_text())
    rows = {(r["metric"], r["axis"]): r for r in data["rows"]}
    summaries = [json.loads((d / "summary.json").read_text()) for d in runs]
    for j, (d, s) in enumerate(zip(runs, summaries, strict=True)):
        run = rundata.load_run(d)
        tr = load_traces(d / "bag", run.params)
        ripple = current_ripple(tr.t_sens, tr.current_A)
        for k, ax in enumerate("ABZW"):
            assert rows["torque_rms_Nm", ax]["values"][j] == s["rms_motor_torque_nm"][ax]
            assert rows["torque_peak_Nm", ax]["values"][j] == s["peak_motor_torque_nm"][ax]
            assert rows["following_error_counts", ax]["values"][j] == s["max_following_error_pulses"][ax]
            assert rows["current_ripple_A", ax]["values"][j] == pytest.approx(ripple[k])
        assert rows["final_tcp_error_mm", "-"]["values"][j] == s["final_tcp_error_mm"]
        # settling: the sweep's definition on the run's own plan
        plan = rundata.run_plan(d, s, run.params)
        assert plan is not None
        want = run_metrics(d, run.params, plan, run=run)["settling_time_s"]
        assert math.isfinite(want) and rows["settling_time_s", "-"]["values"][j] == pytest.approx(want)
    for r in data["rows"]:
        v0, v1 = r["values"]
        if v0 is not None and v1 is not None:
            assert r["diff"][0][0] == pytest.approx(v1 - v0)
    # half the position gain: about twice the following error of the moving axis (w / Kp)
    fe = rows["following_error_counts", "A"]["values"]
    assert 1.7 < fe[1] / fe[0] < 2.3
    with (out / "compare.csv").open(newline="") as fh:
        table = list(csv.reader(fh))
    assert table[0][:2] == ["metric", "axis"] and len(table) == 1 + len(data["rows"])
    assert float(table[1][2]) == data["rows"][0]["values"][0]
    for name in compare.PLOTS:
        assert (out / f"compare_{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = index.read_text()
    assert text.count("data:image/png;base64,") == len(compare.PLOTS) and "kp30" in text and "kp60" in text
    assert math.isfinite(rows["rms_following_error_counts", "A"]["values"][1])
    assert np.isfinite(rows["current_ripple_A", "A"]["values"]).all()


def test_cli_refuses_a_missing_run_before_writing(runs, tmp_path, capsys):
    a, _ = runs
    assert report.main([str(a), "--compare", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert f"error: {tmp_path / 'nope'}: <run>: no such directory" in err
