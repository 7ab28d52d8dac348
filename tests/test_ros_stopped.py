"""A stopped process (SIGSTOP) of the ROS graph, each of the five in turn, through ``scripts/simulate``
as a user runs it (defaults: 5 s stall timeout): the run ends naming the stopped process, within
:data:`BOUND_S` of the SIGSTOP, with a readable bag (docs/faults.md, "A stopped process").

Before the fix a stopped reader (the recorder, or the axis once the servo's watchdog let the plant run
on) made its publisher's ``publish`` fail ("cannot publish data": the reliable keep-all history was
full), that publisher died and the run was blamed on it. Now the publisher holds the message
(``scara_ros.host.Host.publish_held``) and the launcher finds the stopped process in /proc.

Every wait is bounded; whatever the test started is killed by PID at teardown.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import PIDS_FILE, STALL_TIMEOUT_S
from testkit import alive as _alive
from testkit import wait_tick

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ROOT / "scripts" / "simulate"
SHORT = Path(__file__).parent / "data" / "ros_short.yaml"
PROCESSES = ("main", "axis", "servo", "plant", "recorder")
# From SIGSTOP to scripts/simulate's exit: the servo's watchdog (2 s) and the ticks the servo and the
# plant then run on until a writer's history is full, the stall timeout (5 s), the stop of every
# process (SIGCONT, SIGINT, 1.5 s grace per stage, SIGKILL). Measured 6-12 s; the bound leaves room
# for a loaded 2-core machine.
BOUND_S = STALL_TIMEOUT_S + 25.0


@pytest.fixture
def spawned():
    procs: list[subprocess.Popen] = []
    pids: list[int] = []
    yield procs, pids
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGCONT)
            os.kill(pid, signal.SIGKILL)
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)





@pytest.mark.ros
@pytest.mark.parametrize("name", PROCESSES)
def test_stopped_process_is_named_and_the_bag_readable(spawned, tmp_path, name):
    job = tmp_path / "long.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 60.0"))   # still running when stopped
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("ROS_DOMAIN_ID", None)
    p = subprocess.Popen([str(SIMULATE), str(job), "--engine", "ros", "--out", str(out), "--no-report",
                          "--no-progress"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    spawned[0].append(p)
    pids = wait_tick(p, out, 200, 120.0, PIDS_FILE)
    spawned[1].extend(pids.values())
    t_stop = time.monotonic()
    os.kill(pids[name], signal.SIGSTOP)
    try:
        _, err = p.communicate(timeout=BOUND_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the run did not end within {BOUND_S} s of stopping {name}")
    took = time.monotonic() - t_stop
    assert p.returncode == 1, err
    assert f"node {name}" in err and "stopped" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure"]["node"] == name and summary["failure"]["kind"] == "stalled", summary["failure"]
    assert "exited" not in summary["failure"]["message"], summary["failure"]   # no publisher died of it
    with Reader(out / "bag") as r:              # readable, and it holds the run up to the stop
        n = sum(1 for _ in r.messages())
    assert n > 200, n
    for pid in pids.values():
        assert not _alive(pid), f"process {pid} left running"
    print(f"{name}: stopped -> run ended in {took:.1f} s")
