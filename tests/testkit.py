"""Small pieces several test modules share: a tiny job, a live-process check, the wait for a tick."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the short job of the ROS tests (tests/data)
ROS_SHORT_JOB = ROOT / "tests/data/ros_short.yaml"

__all__ = ["TINY_JOB", "alive", "wait_tick", "compiled_runner", "run_records"]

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


def compiled_runner(blocks: tuple[str, ...] = ("main", "axis", "servo", "plant"), end_tick: int = 400,
                    block_ticks: int = 256) -> Any:
    """A compiled runner (scara_engine.compiled.CompiledRunner) of ``blocks`` on the short ROS job;
    ``block_ticks`` as a compiled host makes it."""
    from scara_common.params import load_robot
    from scara_engine.compiled import CompiledRunner
    from scara_engine.graph import build_cores
    from scara_main.controller import from_job_file

    params = load_robot()
    _, plan, _ = from_job_file(ROS_SHORT_JOB, params)
    cores = build_cores(params, plan)
    return CompiledRunner(params, {b: getattr(cores, b) for b in blocks}, end_tick=end_tick,
                          block_ticks=block_ticks, schedules={b: cores.schedules[b] for b in blocks})


def run_records(cr: Any) -> list[tuple[int, bytes]]:
    """(record channel, CDR) of the runner's last run in its order, /diagnostics placeholders left out."""
    from scara_record.blockwriter import REC_HEADER, T

    rec = cr.rec
    nbytes, n, _ = (int(x) for x in rec.io)
    off, cid = rec.off[:n].tolist(), rec.cid[:n].tolist()
    ends = off[1:] + [nbytes]
    buf = bytes(rec.buf[:nbytes])
    channels = set(T.values())
    return [(c, buf[o + REC_HEADER:e]) for o, e, c in zip(off, ends, cid, strict=True) if c in channels]
