"""`scripts/simulate --engine inprocess --fast`: the compiled engine through the CLI gives the
reference engine's bag, message by message, and the same summary figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rosbags.rosbag2 import Reader

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "tests" / "data" / "ros_short.yaml"


def _raw(bag: Path) -> list[tuple[str, int, bytes]]:
    with Reader(bag) as r:
        rows = [(c.topic, t, bytes(d)) for c, t, d in r.messages() if c.topic != "/robot_description"]
    return sorted(rows)


def _simulate(out: Path, *extra: str) -> dict:
    cmd = [sys.executable, "-m", "scara_bringup.cli", str(JOB), "--engine", "inprocess", "--out", str(out),
           "--no-report", "--no-progress", *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    return json.loads((out / "summary.json").read_text())


def test_fast_flag_matches_reference(tmp_path: Path) -> None:
    ref = _simulate(tmp_path / "ref")
    fast = _simulate(tmp_path / "fast", "--fast")
    assert _raw(tmp_path / "ref" / "bag") == _raw(tmp_path / "fast" / "bag")
    for key in ("final_tcp_error_mm", "max_following_error_pulses", "peak_motor_torque_nm", "faults", "sim_time_s"):
        assert fast[key] == ref[key], key


def test_fast_flag_refused_with_ros_engine(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "scara_bringup.cli", str(JOB), "--engine", "ros", "--fast",
           "--out", str(tmp_path / "x")]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 2 and "--fast" in p.stderr
    assert not (tmp_path / "x").exists()
