"""Faults of the graph (docs/ros.md, "Failures"): a node killed, the launcher signalled, a stalled
lockstep, two runs at once, bad input.

Every run goes through ``scripts/simulate`` (a subprocess in its own session) or ``run_ros``;
each run_ros takes its own ROS_DOMAIN_ID (lock file) with LOCALHOST discovery; every wait is
bounded; whatever a test started is killed by PID (SIGKILL) at teardown.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup import cli
from scara_bringup.launcher import PIDS_FILE, run_ros, stalled_node
from scara_common import records as c
from scara_common.timebase import TICK_NS
from scara_engine.inprocess import run_inprocess
from testkit import wait_tick

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ROOT / "scripts" / "simulate"
SHORT = Path(__file__).parent / "data" / "ros_short.yaml"
STOP = 600
PERIODS = {c.TOPIC_SENSORS: 1, c.TOPIC_PWM: 1, c.TOPIC_CLOCK: 5, c.TOPIC_JOINT_STATES: 5, c.TOPIC_MOTOR_STATES: 5,
           c.TOPIC_CURRENT_COMMAND: 5, c.TOPIC_SPEED_COMMAND: 8, c.TOPIC_SETPOINT: 80, c.TOPIC_PAYLOAD: 80,
           c.TOPIC_DESIRED: 80}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie (exited, not reaped by its parent yet) is gone too
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.fixture
def long_job(tmp_path) -> Path:
    """ros_short with a 20 s settle: a run that is still going whenever a test interrupts it."""
    job = tmp_path / "long.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 20.0"))
    return job


@pytest.fixture
def spawned():
    """Started subprocesses and the node PIDs they report; all killed by PID at teardown."""
    procs: list[subprocess.Popen] = []
    pids: list[int] = []
    yield procs, pids
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _simulate(spawned, job: Path, out: Path, engine: str, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("ROS_DOMAIN_ID", None)
    p = subprocess.Popen([str(SIMULATE), str(job), "--engine", engine, "--out", str(out), "--no-report",
                          "--no-progress", *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    spawned[0].append(p)
    return p





def _stamps(bag: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with Reader(bag) as r:
        for conn in r.connections:
            out.setdefault(conn.topic, [])
        for conn, t, _ in r.messages():
            out[conn.topic].append(t)
    return out


def _assert_prefix_of_schedule(bag: Path, min_tick: int, in_flight: int = 0) -> None:
    """Every single-publisher topic holds its schedule from tick 0 to its last message, no gap, and
    the lockstep order holds between them (pwm k needs sensors k, ...). ``in_flight``: sensors
    samples the servo may have received but the recorder not, because their publisher (the plant)
    was killed before delivering them to every reader."""
    stamps = _stamps(bag)
    last = {}
    for topic, p in PERIODS.items():
        got = [t // TICK_NS for t in stamps.get(topic, [])]
        assert got == list(range(0, p * len(got), p)), f"{topic}: gap or disorder"
        last[topic] = got[-1] if got else -1
    assert last[c.TOPIC_SENSORS] >= min_tick
    assert last[c.TOPIC_PWM] <= last[c.TOPIC_SENSORS] + in_flight
    assert last[c.TOPIC_SPEED_COMMAND] <= last[c.TOPIC_SENSORS] + in_flight
    assert last[c.TOPIC_SETPOINT] <= last[c.TOPIC_SENSORS] + 80


def _gone(pids: dict[str, int]) -> None:
    left = [n for n, pid in pids.items() if _alive(pid)]
    assert not left, f"left running: {left}"


# ------------------------------------------------------------------ a node killed with SIGKILL


@pytest.mark.ros
@pytest.mark.parametrize("victim", ["plant", "servo", "axis", "main", "recorder"])
def test_killed_node_stops_the_run_names_it_and_leaves_a_readable_bag(spawned, long_job, tmp_path, victim):
    out = tmp_path / "run"
    p = _simulate(spawned, long_job, out, "ros")
    pids = wait_tick(p, out, 300, 90.0, PIDS_FILE)
    spawned[1].extend(pids.values())
    os.kill(pids[victim], signal.SIGKILL)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 1, err
    assert f"node {victim}" in err and "SIGKILL" in err, err
    _gone(pids)
    bag = out / "bag"
    assert (bag / "metadata.yaml").exists()
    if victim == "recorder":
        assert "recovered" in err
    _assert_prefix_of_schedule(bag, 200 if victim == "recorder" else 300, in_flight=1 if victim == "plant" else 0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["failure"]["node"] == victim
    assert summary["failure"]["kind"] == "node_exited"


# ------------------------------------------------------------------ SIGINT / SIGTERM to scripts/simulate


@pytest.mark.ros
@pytest.mark.parametrize("engine, sig", [("inprocess", signal.SIGINT), ("inprocess", signal.SIGTERM),
                                         ("ros", signal.SIGINT), ("ros", signal.SIGTERM)])
def test_signal_stops_cleanly_and_marks_the_summary(spawned, long_job, tmp_path, engine, sig):
    out = tmp_path / "run"
    p = _simulate(spawned, long_job, out, engine)
    if engine == "ros":
        pids = wait_tick(p, out, 200, 90.0, PIDS_FILE)
        spawned[1].extend(pids.values())
    else:   # the bag directory exists once the engine runs (its signal handlers are installed)
        deadline = time.monotonic() + 60
        while not (out / "bag").exists() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert (out / "bag").exists(), p.communicate()[1] if p.poll() is not None else "no bag"
        time.sleep(1.0)
    os.kill(p.pid, sig)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 128 + sig, err
    assert f"interrupted by {sig.name}" in err
    assert (out / "bag" / "metadata.yaml").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["engine"] == engine
    stamps = _stamps(out / "bag")
    assert stamps[c.TOPIC_SENSORS] and summary["end_tick"] == stamps[c.TOPIC_SENSORS][-1] // TICK_NS
    _assert_prefix_of_schedule(out / "bag", 200 if engine == "ros" else 0)
    if engine == "ros":
        _gone(pids)


# ------------------------------------------------------------------ a stalled lockstep


@pytest.mark.ros
def test_stalled_node_is_detected_named_and_cleaned_up(spawned, long_job, tmp_path):
    out = tmp_path / "run"
    p = _simulate(spawned, long_job, out, "ros", "--stall-timeout", "1.5")
    pids = wait_tick(p, out, 200, 90.0, PIDS_FILE)
    spawned[1].extend(pids.values())
    os.kill(pids["servo"], signal.SIGSTOP)
    _, err = p.communicate(timeout=40)
    assert p.returncode == 1, err
    assert "stalled" in err and "node servo" in err, err
    _gone(pids)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failure"]["kind"] == "stalled" and summary["failure"]["node"] == "servo"
    _assert_prefix_of_schedule(out / "bag", 200)


@pytest.mark.parametrize("last, node", [
    # (the plant publishes /scara/encoder with the sensors of every axis tick, k % 8 == 0)
    # plant has pwm 100 (and payload 80 is not needed at 100): it is the plant that is silent
    ({c.TOPIC_SENSORS: 100, c.TOPIC_ENCODER: 96, c.TOPIC_PWM: 100, c.TOPIC_SPEED_COMMAND: 96, c.TOPIC_SETPOINT: 160,
      c.TOPIC_PAYLOAD: 160}, "plant"),
    # sensors 101 out, pwm 100: the servo needs no speed command at 101 -> the servo
    ({c.TOPIC_SENSORS: 101, c.TOPIC_ENCODER: 96, c.TOPIC_PWM: 100, c.TOPIC_SPEED_COMMAND: 96, c.TOPIC_SETPOINT: 160,
      c.TOPIC_PAYLOAD: 160}, "servo"),
    # servo at 104 needs the enable of speed command 104 (104 % 8 == 0), the axis has sensors and setpoint 80
    ({c.TOPIC_SENSORS: 104, c.TOPIC_ENCODER: 104, c.TOPIC_PWM: 103, c.TOPIC_SPEED_COMMAND: 96, c.TOPIC_SETPOINT: 160,
      c.TOPIC_PAYLOAD: 160}, "axis"),
    # servo at 160 needs speed command 160, the axis needs setpoint 160, which main has not sent
    ({c.TOPIC_SENSORS: 160, c.TOPIC_ENCODER: 160, c.TOPIC_PWM: 159, c.TOPIC_SPEED_COMMAND: 152, c.TOPIC_SETPOINT: 80,
      c.TOPIC_PAYLOAD: 80}, "main"),
    # the plant at 160 waits for payload 160
    ({c.TOPIC_SENSORS: 160, c.TOPIC_ENCODER: 160, c.TOPIC_PWM: 160, c.TOPIC_SPEED_COMMAND: 160, c.TOPIC_SETPOINT: 80,
      c.TOPIC_PAYLOAD: 80}, "main"),
])
def test_stalled_node_follows_the_lockstep_rules(last, node):
    assert stalled_node(last)[0] == node


# ------------------------------------------------------------------ two runs at the same time


def _messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as r:
        for conn, t, data in r.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    return {k: sorted(v) if k == c.TOPIC_DIAGNOSTICS else v for k, v in out.items()}


@pytest.mark.ros
def test_two_concurrent_runs_are_isolated_and_equal_to_a_run_alone(tmp_path):
    ref = run_inprocess(SHORT, out_dir=tmp_path / "alone", progress=False, end_tick=STOP)
    results: dict[int, object] = {}
    errors: list[BaseException] = []

    def go(i: int) -> None:
        try:
            # two graphs = 10 processes on 2 cores: a generous stall bound, this test is about isolation
            results[i] = run_ros(SHORT, None, tmp_path / f"ros{i}", progress=False, stop_tick=STOP, timeout_s=120,
                                 stall_timeout_s=30.0)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=180)
    try:
        assert not errors, errors
        assert not any(t.is_alive() for t in threads)
        r0, r1 = results[0], results[1]
        assert r0.domain_id != r1.domain_id
        want = _messages(ref.bag)
        for r in (r0, r1):
            assert r.returncode == 0, (r.returncode, r.message)
            assert _messages(r.bag) == want        # nothing of the other run leaked in
    finally:
        for r in results.values():
            for pid in r.pids.values():
                if _alive(pid):
                    os.kill(pid, signal.SIGKILL)
    for r in results.values():
        _gone(r.pids)


# ------------------------------------------------------------------ bad input


@pytest.fixture
def no_nodes(monkeypatch):
    """Fail the test if the launcher starts any process or the engine runs."""
    import scara_bringup.launcher
    import scara_engine.inprocess

    def boom(*a, **k):
        raise AssertionError("a run started on bad input")

    monkeypatch.setattr(scara_bringup.launcher, "start_process", boom)
    monkeypatch.setattr(scara_bringup.launcher, "run_ros", boom)
    monkeypatch.setattr(scara_engine.inprocess, "run_inprocess", boom)


@pytest.mark.parametrize("engine", ["inprocess", "ros"])
@pytest.mark.parametrize("what, text, needles", [
    # the flow mapping opened on line 4 is still open when line 5 starts
    ("job", "job: x\nrobot: null\npoints:\n  p0: {joints: [0, 0, 0, 0]\nstart: p0\n", [":5:", "not valid YAML"]),
    ("job", SHORT.read_text().replace("speed: 50", "speed: 150"), ["speed"]),
    ("job", SHORT.read_text().replace("start: p0", "start: p9"), ["start"]),
    ("robot", "table1_specification: [1, 2\n", ["yaml:2: <yaml>", "not valid YAML"]),
    ("robot", "table1_specification: 3\n", ["table1_specification", "must be a mapping"]),
], ids=["job-yaml", "job-speed", "job-start", "robot-yaml", "robot-key"])
def test_bad_input_exits_2_before_anything_starts(no_nodes, tmp_path, capsys, engine, what, text, needles):
    bad = tmp_path / f"bad_{what}.yaml"
    bad.write_text(text)
    out = tmp_path / "run"
    args = [str(bad if what == "job" else SHORT), "--engine", engine, "--out", str(out), "--no-progress"]
    if what == "robot":
        args += ["--robot", str(bad)]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(bad) in err, err
    for n in needles:
        assert n in err, err
    assert not out.exists()


@pytest.mark.ros
def test_recorder_crash_after_closing_the_bag_is_a_warning_not_a_failure(tmp_path, monkeypatch, capfd):
    """A crash in the ROS teardown after the bag is complete (seen once: SIGSEGV) loses nothing."""
    import scara_bringup.launcher as launcher

    real = launcher.stop_processes

    def crashed_recorder(procs, *a, **k):
        codes = real(procs, *a, **k)
        return {n: (-signal.SIGSEGV if n == "recorder" else v) for n, v in codes.items()}

    monkeypatch.setattr(launcher, "stop_processes", crashed_recorder)
    r = run_ros(SHORT, None, tmp_path / "ros", progress=False, stop_tick=STOP, timeout_s=120)
    assert r.returncode == 0 and not r.recovered, r.message
    assert "recorder killed by SIGSEGV after closing the bag" in capfd.readouterr().err
    ref = run_inprocess(SHORT, out_dir=tmp_path / "alone", progress=False, end_tick=STOP)
    assert _messages(r.bag) == _messages(ref.bag)
