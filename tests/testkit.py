"""Small pieces several test modules share: a tiny job, a live-process check, the wait for a tick."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

__all__ = ["TINY_JOB", "alive", "wait_tick"]

#: a 2 deg move of A with a short settle: the smallest job that plans, runs and summarizes
TINY_JOB = """\
job: tiny
points:
  p0: {joints: [0.0, 30.0, 10.0, 0.0]}
  p1: {joints: [2.0, 30.0, 10.0, 0.0]}
start: p0
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 0.0}
settle: 0.06
"""


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, exited but not reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_tick(p: subprocess.Popen, out: Path, tick: int, timeout_s: float, pids_file: str) -> dict[str, int]:
    """Poll the recorder's progress file of the run ``p`` writes into ``out`` until /clock passed
    ``tick``; returns the run's PIDs (``out/pids_file``). Fails the test if the run ends first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            prog = json.loads((out / "recorder_progress.json").read_text())
            if prog["clock_tick"] >= tick and (out / pids_file).exists():
                return json.loads((out / pids_file).read_text())
        except (OSError, ValueError, KeyError):
            pass
        if p.poll() is not None:
            pytest.fail(f"simulate ended early ({p.returncode}): {p.communicate()[1]}")
        time.sleep(0.05)
    pytest.fail(f"no /clock tick {tick} within {timeout_s} s")
