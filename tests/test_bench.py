"""scripts/bench --quick: every documented figure is measured on the runs it names, or null with a real reason.

Behaviour only (no speed assertions: wall-clock numbers depend on the machine and its load). A
figure this machine can measure must be measured: the in-process and sweep figures always, the
ROS figures whenever rclpy is importable (it is a pinned requirement); ``null`` plus a reason is
accepted only for what the machine cannot measure.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scara_common.timebase import TICK_NS
from scara_design import bench, sweep

ROOT = Path(__file__).resolve().parents[1]
TICK_S = TICK_NS * 1e-9
CAN_RUN_ROS = importlib.util.find_spec("rclpy") is not None
ROS_KEYS = ("ros_switched_rtf", "ros_startup_s", "ros_hop_latency_us")
# the --quick lengths (bench.run_bench): in-process runs to tick 400, cost ratio 800 vs 200 ticks, ROS to 100
QUICK_INPROCESS_TICKS, QUICK_SHORT, QUICK_LONG, QUICK_ROS_TICKS = 400, 200, 800, 100


def _positive(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, str]:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(ROOT / ".cache" / "numba"), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-m", "scara_design.bench", "--quick", "--out", str(out)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert str(out) in r.stdout
    return json.loads(out.read_text()), r.stdout


@pytest.mark.ros
def test_every_documented_key_is_printed_and_measured(quick) -> None:
    res, stdout = quick
    assert set(bench.KEYS) <= set(res) and res["quick"] is True
    table = stdout[stdout.index("measurement"):]
    for key in bench.KEYS:
        line = next(ln for ln in table.splitlines() if ln.startswith(key + " "))
        if key in ROS_KEYS and not CAN_RUN_ROS:
            continue
        assert "null" not in line, line


@pytest.mark.ros
def test_in_process_figures_come_from_the_runs_they_name(quick) -> None:
    res, _ = quick
    for mode in ("switched", "averaged"):
        for key in (f"inprocess_{mode}", f"inprocess_reference_{mode}"):
            r = res[key]
            assert r["sim_s"] == pytest.approx(QUICK_INPROCESS_TICKS * TICK_S), key   # ran to the asked tick
            assert _positive(r["wall_s"]) and res[f"{key}_rtf"] == pytest.approx(r["sim_s"] / r["wall_s"])
        assert len(res[f"inprocess_{mode}"]["rtf_samples"]) == 1          # --quick: one repeat
    obs = res["inprocess_averaged_observe"]                               # a sweep run's recording
    assert obs["sim_s"] == pytest.approx(QUICK_INPROCESS_TICKS * TICK_S) and len(obs["rtf_samples"]) == 1
    assert res["inprocess_averaged_observe_rtf"] == pytest.approx(obs["sim_s"] / obs["wall_s"])
    assert obs["topics"] == list(sweep.OBSERVE_TOPICS)
    assert _positive(res["plant_period_us"]) and _positive(res["reference_numpy_rtf"])
    lvs = res["long_vs_short"]
    assert [r["ticks"] for r in lvs["short"]] == [QUICK_SHORT] and [r["ticks"] for r in lvs["long"]] == [QUICK_LONG]
    assert res["cost_per_sim_s_ratio_long_vs_short"] == pytest.approx(
        lvs["long_wall_per_sim_s"] / lvs["short_wall_per_sim_s"])
    assert _positive(res["peak_rss_mb"]["inprocess"])
    sw = res["sweep"]                                                     # a sweep can always be measured
    assert sw["runs"] == 8 and _positive(sw["wall_1_worker_s"]) and _positive(sw["wall_2_workers_s"])
    assert res["sweep_speedup"] == pytest.approx(sw["wall_1_worker_s"] / sw["wall_2_workers_s"])
    assert sw["spec"] == str(bench.BENCH_SWEEP) and len(sweep.load_spec(bench.BENCH_SWEEP).runs) == 8
    assert res["sweep_runs_per_min"] == pytest.approx(8 * 60.0 / sw["wall_2_workers_s"])


@pytest.mark.ros
def test_ros_figures_are_measured_on_the_graph(quick) -> None:
    res, _ = quick
    if not CAN_RUN_ROS:   # the only case where null is acceptable: no rclpy on this machine
        assert all(res[k] is None and res[f"{k}_reason"] for k in ROS_KEYS)
        return
    ros = res["ros"]
    assert ros["sim_s"] == pytest.approx(QUICK_ROS_TICKS * TICK_S)
    assert 0 < ros["tick_wall_s"] < ros["wall_s"]
    assert res["ros_switched_rtf"] == pytest.approx(ros["sim_s"] / ros["tick_wall_s"])
    assert _positive(res["ros_startup_s"]) and res["ros_startup_s"] == ros["startup_s"]
    assert set(ros["cpu_s"]) == {"plant", "servo", "axis", "main", "recorder"}
    assert all(_positive(v) for v in ros["cpu_s"].values())
    hop = res["ros_hop_latency_us"]
    assert hop["samples"] > 0 and _positive(hop["median"]) and hop["p99"] >= hop["median"]
    rss = res["peak_rss_mb"]["ros"]
    assert set(rss) == {"plant", "servo", "axis", "main", "recorder"} and all(_positive(v) for v in rss.values())


@pytest.mark.ros
def test_a_reason_only_explains_a_missing_figure(quick) -> None:
    res, _ = quick
    reasons = {k[:-len("_reason")]: v for k, v in res.items() if k.endswith("_reason")}
    for key, why in reasons.items():
        assert key in bench.KEYS and res[key] is None, (key, res.get(key))
        assert isinstance(why, str) and why.strip(), key
    assert not reasons if CAN_RUN_ROS else set(reasons) == set(ROS_KEYS)
    m = res["machine"]
    assert m["cores"] == os.cpu_count() and m["python"] == ".".join(map(str, sys.version_info[:3]))
    for key in ("cpu_model", "numpy", "numba", "rclpy", "rosbags"):
        assert m[key], key


def test_bench_table_prints_null_and_the_reason_for_missing(capsys: pytest.CaptureFixture[str]) -> None:
    res = {k: None for k in bench.KEYS}
    res["ros_switched_rtf_reason"] = "no launcher"
    res["plant_period_us"] = 12.5
    bench.print_table(res)
    out = capsys.readouterr().out
    assert "no launcher" in out and "12.5" in out and out.count("null") == len(bench.KEYS) - 1


@pytest.mark.ros
def test_ros_measurements_come_from_the_child_processes(quick: tuple[dict, str]) -> None:
    res, _ = quick
    # with ROS available every ROS measurement is there (scara_bringup.bench_ros ran), no reason instead
    assert not any(k.startswith("ros_") and k.endswith("_reason") for k in res), res
    assert _positive(res["ros_switched_rtf"]) and _positive(res["ros_startup_s"])
    assert res["ros_hop_latency_us"]["samples"] > 0
    assert set(res["peak_rss_mb"]["ros"]) == {"plant", "servo", "axis", "main", "recorder"}
    assert res["ros"]["tick_wall_s"] > 0 and res["ros"]["sim_s"] == pytest.approx(100 * 2e-4)


@pytest.mark.ros
def test_real_time_figures_come_from_the_real_time_runs(quick: tuple[dict, str]) -> None:
    res, _ = quick
    rt = res["realtime"]
    # the composed drive at the quick rtf, the speed command delayed one axis period
    assert rt["master"] == "servo+plant" and rt["rtf_requested"] == 0.1
    assert rt["delays"] == {"servo.speed_command": 8} and set(rt["links"]) >= {"servo.speed_command"}
    assert res["realtime_miss_ratio"] == rt["miss_ratio"] == (rt["misses"] / rt["due"]) and rt["due"] > 0
    assert res["realtime_rtf_achieved"] == rt["rtf_achieved"] and _positive(rt["rtf_achieved"])
    assert res["realtime_tcp_after_moves_mm"] == max(rt["tcp_after_moves_mm"]) and len(rt["tcp_after_moves_mm"]) == 1
    # the smallest PWM delay tried that kept the misses at or below 0.1 %
    tried = res["realtime_separate"]
    assert tried[-1]["ok"] and tried[-1]["pwm_delay_ticks"] == res["realtime_min_delay_ticks_separate"]
    assert tried[-1]["miss_ratio"] <= 0.001 and not any(t.get("ok") for t in tried[:-1])
    assert all(t["pwm_delay_ticks"] == 80 for t in tried) and len(tried) <= 2     # quick: the largest, twice at most
    # the machine's floor: the bare loop ran 1 s of 0.2 ms periods against the speed command's slack
    m = res["realtime_machine"]
    assert m["periods"] == 5000 and m["slack_us"] == pytest.approx(1600.0)
    assert res["realtime_machine_late_ratio"] == m["late_ratio"] and 0.0 <= m["late_ratio"] <= 1.0
    assert res["realtime_steal_ratio"] is None or 0.0 <= res["realtime_steal_ratio"] <= 1.0


def test_composed_floors_are_the_cpu_and_latency_bounds_of_the_measured_costs() -> None:
    res = {"ros_hop_latency_us": {"median": 150.0},
           "ros_composed_drive": {"cpu_us_per_tick": {"servo+plant": 100.0, "axis": 50.0, "main": 30.0,
                                                      "recorder": 120.0}},
           "ros_composed_all": {"cpu_us_per_tick": {"main+axis+servo+plant": 60.0, "recorder": 80.0}}}
    bench._composed_floors(res)
    f, cores = res["ros_composed_floor"], os.cpu_count()
    assert f["composed_drive"]["cpu_rtf"] == pytest.approx(cores * 200.0 / 300.0)
    drive = f["composed_drive"]
    assert drive["busiest"] == "recorder" and drive["process_rtf"] == pytest.approx(200 / 120)
    assert f["composed_drive"]["latency_rtf"] == pytest.approx(1600.0 / (2 * 150.0 + 8 * 100.0))
    assert f["composed_all"]["process_rtf"] == pytest.approx(2.5) and "latency_rtf" not in f["composed_all"]


def test_composed_layouts_report_the_median_run_of_interleaved_repeats(monkeypatch, tmp_path) -> None:
    """Each composed layout runs REPEATS times, the layouts taking turns; the run of median RTF is
    reported with every run's RTF; failed runs are left out of the median, all failed gives a reason."""
    order: list[str] = []
    rtfs = {"composed_drive": iter([1.5, None, 1.2]), "composed_all": iter([3.1, 2.2, 2.9])}

    def fake(job, out, stop_tick, compose):
        name = next(n for n, c in bench.LAYOUTS.items() if c == compose)
        order.append(name)
        r = next(rtfs[name])
        return {"rtf": r, "reason": "run failed: x"} if r is None else {"rtf": r, "cpu_us_per_tick": {"p": r}}

    monkeypatch.setattr(bench, "_ros_layout", fake)
    res = bench._composed_layouts(tmp_path, 3, None)
    assert order == ["composed_drive", "composed_all"] * 3
    assert res["ros_composed_all_rtf"] == 2.9 and res["ros_composed_all"]["runs"] == [3.1, 2.2, 2.9]
    assert res["ros_composed_all"]["cpu_us_per_tick"] == {"p": 2.9}         # the median run's costs
    assert res["ros_composed_drive_rtf"] == 1.2 and res["ros_composed_drive"]["runs"] == [1.5, None, 1.2]
    rtfs["composed_drive"], rtfs["composed_all"] = iter([None]), iter([None])
    res = bench._composed_layouts(tmp_path, 1, None)
    assert res["ros_composed_drive_rtf"] is None and res["ros_composed_drive_rtf_reason"] == "run failed: x"
