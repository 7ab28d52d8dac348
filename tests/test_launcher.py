"""The launcher's failure rows (docs/ros.md, "Failures"; scara_bringup.launcher): the stop with its
SIGKILL after the grace period, the domain lock of a crashed launcher, the timeout, and a node that
dies of an exception mid-run.

Graph runs take their own ROS_DOMAIN_ID (lock file) with LOCALHOST discovery; every wait is
bounded; whatever a test started is killed by PID at teardown.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import GRACE_S, PIDS_FILE, DomainLock, RosRunError, ros_env, run_ros, stop_processes
from scara_common import msgfields as wire
from scara_common import records as c
from scara_record import cdr as messages

ROOT = Path(__file__).resolve().parents[1]
SHORT = Path(__file__).parent / "data" / "ros_short.yaml"
SIMULATE = ROOT / "scripts" / "simulate"
RUN_NODE = ROOT / "scripts" / "run-node"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (ProcessLookupError, OSError):
        return False


def _wait_gone(pids, timeout_s: float) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


@pytest.fixture
def spawned():
    """Processes (Popen) and bare PIDs a test started: SIGKILLed by PID at teardown."""
    procs: list[subprocess.Popen] = []
    pids: list[int] = []
    yield procs, pids
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGCONT)
            os.kill(pid, signal.SIGKILL)


@pytest.fixture
def long_job(tmp_path) -> Path:
    """ros_short with a 20 s settle: still running whenever a test interrupts it."""
    job = tmp_path / "long.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 20.0"))
    return job


# ------------------------------------------------------------------ stop: SIGINT, then SIGKILL after the grace


def _child(spawned, code: str) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True)
    spawned[0].append(p)
    assert p.stdout.readline().strip() == "up"      # its SIGINT disposition is in place
    return p


def test_stop_sigints_then_sigkills_what_outlives_the_grace(spawned):
    polite = _child(spawned, "import time\nprint('up', flush=True)\ntime.sleep(60)")     # KeyboardInterrupt
    stubborn = _child(spawned, "import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                               "print('up', flush=True)\ntime.sleep(60)")
    done = _child(spawned, "print('up', flush=True)")
    done.wait(timeout=10)
    grace = 0.5
    t0 = time.monotonic()
    codes = stop_processes({"polite": polite, "stubborn": stubborn, "done": done}, grace)
    took = time.monotonic() - t0
    assert codes["polite"] == -signal.SIGINT              # ended by its own SIGINT handling (KeyboardInterrupt)
    assert codes["stubborn"] == -signal.SIGKILL           # ignored SIGINT: killed after the grace
    assert codes["done"] == 0                             # already gone: left as it was
    assert took >= grace and not _alive(stubborn.pid)
    assert GRACE_S == 1.5                                 # the documented grace per stop stage


# ------------------------------------------------------------------ the domain lock of a crashed launcher


def test_a_held_domain_is_refused_and_freed_when_its_holder_is_killed(spawned):
    for _ in range(5):   # another run on this machine may take the id between our probe and the child
        probe = DomainLock()
        domain = probe.id
        probe.release()
        p = _child(spawned, "import sys, time\nfrom scara_bringup.launcher import DomainLock\n"
                            f"lock = DomainLock({domain})\nprint('up', flush=True)\ntime.sleep(60)")
        if p.poll() is None:
            break
    with pytest.raises(RosRunError):
        DomainLock(domain)                                # held by the child
    p.kill()                                              # a crash: no finally, no atexit
    p.wait(timeout=10)
    lock = DomainLock(domain)                             # flock died with its holder
    assert lock.id == domain
    lock.release()


@pytest.mark.ros
def test_a_killed_launcher_frees_its_domain_and_takes_its_nodes_down(spawned, long_job, tmp_path):
    """SIGKILL to scripts/simulate mid-run (no finally, no atexit): the nodes it started stop by
    themselves (they must not go on publishing in a domain whose lock is free again) and the id is free."""
    out = tmp_path / "run"
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    p = subprocess.Popen([str(SIMULATE), str(long_job), "--engine", "ros", "--out", str(out), "--no-report",
                          "--no-progress"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         start_new_session=True)
    spawned[0].append(p)
    deadline = time.monotonic() + 90
    pids: dict[str, int] = {}
    while time.monotonic() < deadline and p.poll() is None:
        try:
            prog = json.loads((out / "recorder_progress.json").read_text())
            if prog["clock_tick"] >= 100 and (out / PIDS_FILE).exists():
                pids = json.loads((out / PIDS_FILE).read_text())
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    assert pids, p.stderr.read() if p.poll() is not None else "no tick 100 within 90 s"
    spawned[1].extend(pids.values())
    environ = Path(f"/proc/{pids['plant']}/environ").read_bytes().split(b"\0")
    domain = int(next(e for e in environ if e.startswith(b"ROS_DOMAIN_ID=")).split(b"=", 1)[1])
    p.kill()
    p.wait(timeout=10)
    left = _wait_gone(pids.values(), 15.0)
    assert not left, f"nodes left running after the launcher died: {[n for n, v in pids.items() if v in left]}"
    lock = DomainLock(domain)
    lock.release()
    assert (out / "bag" / "metadata.yaml").exists()       # the recorder closed its bag on the way out


# ------------------------------------------------------------------ timeout


@pytest.mark.ros
def test_timeout_stops_the_run_and_marks_the_summary(spawned, long_job, tmp_path):
    timeout = 8.0
    t0 = time.monotonic()
    r = run_ros(long_job, None, tmp_path / "run", progress=False, timeout_s=timeout)
    spawned[1].extend(r.pids.values())
    assert time.monotonic() - t0 >= timeout
    assert r.returncode == 1 and r.interrupted and r.failed_node is None
    assert r.message.startswith(f"timeout after {timeout:.0f} s at simulated tick")
    assert not [n for n, pid in r.pids.items() if _alive(pid)]
    s = json.loads((r.run_dir / "summary.json").read_text())
    assert s["interrupted"] is True
    assert s["failure"] == {"node": None, "kind": "timeout", "message": r.message}
    (f,) = [x for x in s["faults"] if x["kind"] == "timeout"]
    assert f["unit"] == "launcher" and f["tick"] == max(r.last_tick, 0)
    with Reader(r.bag):                                   # closed and readable
        pass


# ------------------------------------------------------------------ a node dies of an exception mid-run


def _statuses(bag: Path) -> list[tuple[int, wire.DiagStatus]]:
    out = []
    ts = messages.typestore()
    with Reader(bag) as r:
        for conn, _t, raw in r.messages():
            if conn.topic == c.TOPIC_DIAGNOSTICS:
                tick, sts = wire.decode_diagnostics(messages.from_rosbags(ts.deserialize_cdr(raw, conn.msgtype)))
                out += [(tick, st) for st in sts]
    return out


@pytest.mark.ros
def test_a_node_dying_of_an_exception_sends_its_last_error_status(spawned, long_job, tmp_path):
    """A second main controller started by hand in the run's domain duplicates setpoint 0 and payload 0:
    the lockstep of the axis (or the plant) refuses the duplicate, the node logs it, publishes one
    /diagnostics ERROR naming the exception, exits 1, and the launcher names it."""
    probe = DomainLock()
    domain = probe.id
    probe.release()
    # under a node name of its own: the launcher's bring-up manages the graph's /scara_main, and a second
    # node answering as /scara_main would take (and refuse) its configure request
    intruder = subprocess.Popen([str(RUN_NODE), "main", "--ros-args", "-r", "__node:=scara_main_intruder",
                                 "-p", f"job:={long_job}"],
                                env=ros_env(domain), stdout=(tmp_path / "intruder.log").open("wb"),
                                stderr=subprocess.STDOUT, start_new_session=True)
    spawned[0].append(intruder)
    r = run_ros(long_job, None, tmp_path / "run", progress=False, domain_id=domain, timeout_s=120)
    spawned[1].extend(r.pids.values())
    assert r.returncode == 1 and r.failed_node in ("axis", "plant"), r.message
    assert f"node {r.failed_node} exited with code 1" in r.message
    name = {"axis": wire.NODE_AXIS, "plant": wire.NODE_PLANT}[r.failed_node]
    log = (r.run_dir / "logs" / f"{r.failed_node}.log").read_text()
    assert "LockstepError" in log
    last = [st for _, st in _statuses(r.bag) if st.name == name][-1]
    assert last.level == wire.LEVEL_ERROR and last.message.startswith("LockstepError: "), last
    s = json.loads((r.run_dir / "summary.json").read_text())
    assert s["failure"]["node"] == r.failed_node and s["failure"]["kind"] == "node_exited"
