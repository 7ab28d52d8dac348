"""scripts/bench --quick: the JSON has every documented key with values of the right types.

Behaviour only (no speed assertions: wall-clock numbers depend on the machine and its load).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scara_design import bench

ROOT = Path(__file__).resolve().parents[1]


def _positive(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(ROOT / ".cache" / "numba"), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-m", "scara_design.bench", "--quick", "--out", str(out)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert str(out) in r.stdout
    for key in bench.KEYS:  # the printed table names every measurement
        assert key in r.stdout
    return json.loads(out.read_text())


def test_every_documented_key(quick: dict) -> None:
    assert set(bench.KEYS) <= set(quick)
    assert quick["quick"] is True


def test_rates_and_costs_are_positive_numbers(quick: dict) -> None:
    for key in ("inprocess_switched_rtf", "inprocess_averaged_rtf", "plant_period_us", "reference_numpy_rtf",
                "cost_per_sim_s_ratio_long_vs_short"):
        assert _positive(quick[key]), (key, quick[key])
    assert quick["sweep_speedup"] is None and quick["sweep_speedup_reason"] or _positive(quick["sweep_speedup"])


def test_ros_values_or_reasons(quick: dict) -> None:
    # either a measurement or null with a reason key
    for key in ("ros_switched_rtf", "ros_startup_s"):
        v = quick[key]
        assert _positive(v) or (v is None and quick.get("ros_switched_rtf_reason")), (key, v)
    hop = quick["ros_hop_latency_us"]
    if hop is None:
        assert quick["ros_hop_latency_us_reason"]
    else:
        assert _positive(hop["median"]) and _positive(hop["p99"]) and hop["p99"] >= hop["median"]


def test_peak_rss_and_machine(quick: dict) -> None:
    rss = quick["peak_rss_mb"]
    assert _positive(rss["inprocess"])
    if rss["ros"] is not None:
        assert all(_positive(v) for v in rss["ros"].values())
        assert {"plant", "servo", "axis", "main", "recorder"} <= set(rss["ros"])
    m = quick["machine"]
    assert m["cores"] == os.cpu_count()
    for key in ("cpu_model", "python", "numpy", "numba", "rclpy"):
        assert key in m
    assert m["python"] == ".".join(map(str, sys.version_info[:3]))


def test_bench_table_prints_null_for_missing(capsys: pytest.CaptureFixture[str]) -> None:
    res = {k: None for k in bench.KEYS}
    res["ros_switched_rtf_reason"] = "no launcher"
    res["plant_period_us"] = 12.5
    bench.print_table(res)
    out = capsys.readouterr().out
    assert "no launcher" in out and "12.5" in out and out.count("null") == len(bench.KEYS) - 1


@pytest.mark.ros
def test_ros_measurements_come_from_the_child_processes(quick: dict) -> None:
    # with ROS available every ROS measurement is there (scara_bringup.bench_ros ran), no reason instead
    assert not any(k.startswith("ros_") and k.endswith("_reason") for k in quick), quick
    assert _positive(quick["ros_switched_rtf"]) and _positive(quick["ros_startup_s"])
    assert quick["ros_hop_latency_us"]["samples"] > 0
    assert set(quick["peak_rss_mb"]["ros"]) == {"plant", "servo", "axis", "main", "recorder"}
    assert quick["ros"]["tick_wall_s"] > 0 and quick["ros"]["sim_s"] == pytest.approx(100 * 2e-4)
