"""scripts/run-node: each node starts, refuses bad parameters clearly, stops on SIGINT/SIGTERM with exit 0,
dies of any other fault with a /diagnostics ERROR and exit 1; a graph started by hand (params file with a
``/**`` section, the plant in its ``q0`` + ``stop_tick`` mode) recorded by ``scripts/record`` with a topic
subset gives the in-process engine's messages."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from scara_bringup.launcher import DomainLock, ros_env
from scara_common import records as c

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
RUN_NODE = ROOT / "scripts" / "run-node"
RECORD = ROOT / "scripts" / "record"
JOB = Path(__file__).parent / "data" / "ros_short.yaml"
UP = ("]: ready", "waiting for the subscribers")


@pytest.fixture
def spawn(tmp_path):
    """Start scripts/run-node in a fresh domain; every process is killed by PID at teardown."""
    lock = DomainLock()
    procs: list[subprocess.Popen] = []

    def start(*args: str, script: Path = RUN_NODE) -> tuple[subprocess.Popen, Path]:
        log = tmp_path / f"{len(procs)}.log"
        p = subprocess.Popen([str(script), *args], env=ros_env(lock.id), stdout=log.open("wb"),
                             stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        return p, log

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    lock.release()


def _wait_for(log: Path, p: subprocess.Popen, needles: tuple[str, ...], timeout_s: float = 30.0) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace")
        if any(n in text for n in needles):
            return text
        if p.poll() is not None:
            pytest.fail(f"exited early ({p.returncode}): {text}")
        time.sleep(0.05)
    pytest.fail(f"not up within {timeout_s} s: {log.read_text(errors='replace')}")


@pytest.mark.parametrize("node, args", [
    ("main", ["-p", f"job:={JOB}"]),
    ("axis", []),
    ("servo", []),
    ("plant", ["-p", f"job:={JOB}", "-p", "pwm_mode:=averaged"]),
    ("recorder", ["-p", "out:=BAG"]),
])
def test_node_starts_and_stops_on_sigint(spawn, tmp_path, node, args):
    args = [a.replace("BAG", str(tmp_path / "bag")) for a in args]
    p, log = spawn(node, "--ros-args", *args)
    _wait_for(log, p, UP)
    os.kill(p.pid, signal.SIGINT)
    assert p.wait(timeout=15) == 0, log.read_text(errors="replace")
    if node == "recorder":
        assert (tmp_path / "bag" / "metadata.yaml").exists()     # closed cleanly


@pytest.mark.parametrize("node, args", [
    ("plant", ["-p", f"job:={JOB}"]),
    ("recorder", ["-p", "out:=BAG"]),
])
def test_node_stops_on_sigterm(spawn, tmp_path, node, args):
    args = [a.replace("BAG", str(tmp_path / "bag")) for a in args]
    p, log = spawn(node, "--ros-args", *args)
    _wait_for(log, p, UP)
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=15) == 0, log.read_text(errors="replace")
    if node == "recorder":
        assert (tmp_path / "bag" / "metadata.yaml").exists()     # closed cleanly


@pytest.mark.parametrize("node, args, needle", [
    ("plant", ["-p", f"job:={JOB}", "-p", "pwm_mode:=bogus"], "parameter 'pwm_mode': must be one of"),
    ("plant", ["-p", "stop_tick:=abc"], "parameter 'stop_tick': must be of type int"),
    ("plant", [], "give a job, or both q0 and stop_tick"),
    ("main", [], "parameter 'job': is required"),
    ("main", ["-p", "job:=/nonexistent/job.yaml"], "parameter 'job': no such file"),
    ("servo", ["-p", "robot_file:=/nonexistent.yaml"], "parameter 'robot_file': no such file"),
    ("recorder", ["-p", "out:=/tmp/x", "-p", "topics:=['/nope']"], "parameter 'topics': unknown topics"),
    ("plant", ["-p", f"job:={JOB}", "-p", "payload_kgg:=5.0"], "parameter 'payload_kgg': unknown parameter"),
    ("plant", ["-p", f"job:={JOB}", "-p", "payload_kg:=5.0"], "parameter 'payload_kg': the job gives the payload"),
    ("plant", ["-p", "q0:=[0.0, 0.0, 0.0, 0.0]", "-p", "stop_tick:=10", "-p", "payload_kg:=-1.0"],
     "parameter 'payload_kg': must be >= 0 kg"),
    ("recorder", ["-p", "out:=/tmp/x", "-p", "topic:=x"], "parameter 'topic': unknown parameter"),
])
def test_invalid_parameters_are_refused(spawn, node, args, needle):
    p, log = spawn(node, "--ros-args", *args)
    assert p.wait(timeout=30) == 2
    assert needle in log.read_text(errors="replace")


def test_params_file(spawn, tmp_path):
    f = tmp_path / "params.yaml"
    f.write_text(f"/scara_plant:\n  ros__parameters:\n    job: {JOB}\n    pwm_mode: sideways\n")
    p, log = spawn("plant", "--ros-args", "--params-file", str(f))
    assert p.wait(timeout=30) == 2
    assert "parameter 'pwm_mode': must be one of ['switched', 'averaged'], got 'sideways'" in log.read_text()


def test_invalid_robot_file_content(spawn, tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("table1_specification: 3\n")
    p, log = spawn("axis", "--ros-args", "-p", f"robot_file:={bad}")
    assert p.wait(timeout=30) == 2
    assert "parameter 'robot_file'" in log.read_text() and "must be a mapping" in log.read_text()


def test_params_file_wildcard_section_reaches_every_node_and_holds_only_common_parameters(spawn, tmp_path):
    """``/**`` applies to each node (a robot_file there is the node's); a parameter one node does not
    take is refused there, not silently ignored (docs/ros.md: only robot_file, record, start_timeout_s)."""
    f = tmp_path / "params.yaml"
    f.write_text("/**:\n  ros__parameters:\n    robot_file: /nonexistent/robot.yaml\n")
    p, log = spawn("axis", "--ros-args", "--params-file", str(f))
    assert p.wait(timeout=30) == 2
    assert "parameter 'robot_file': no such file" in log.read_text()
    f.write_text(f"/**:\n  ros__parameters:\n    job: {JOB}\n")
    p, log = spawn("servo", "--ros-args", "--params-file", str(f))
    assert p.wait(timeout=30) == 2
    assert "parameter 'job': unknown parameter" in log.read_text()


def _bag_statuses(bag: Path) -> list[tuple[int, object]]:
    from rosbags.rosbag2 import Reader
    from scara_common import msgfields as wire
    from scara_record import cdr as messages

    ts, out = messages.typestore(), []
    with Reader(bag) as r:
        for conn, _t, raw in r.messages():
            tick, sts = wire.decode_diagnostics(messages.from_rosbags(ts.deserialize_cdr(raw, conn.msgtype)))
            out += [(tick, st) for st in sts]
    return out


def test_any_other_fault_is_a_diagnostics_error_and_exit_1(spawn, tmp_path):
    """The plant alone (q0 + stop_tick mode) cannot publish its first sensors (no servo, axis, main):
    after start_timeout_s it fails with a TimeoutError, reports it on /diagnostics (ERROR) and exits 1.
    The recorder (scripts/record, /diagnostics only) started first holds that last status (``record``:
    the status waits for the recorder to be matched, as every first message does)."""
    bag = tmp_path / "bag"
    rec, rec_log = spawn("--out", str(bag), "/diagnostics", script=RECORD)
    _wait_for(rec_log, rec, ("recording",))
    p, log = spawn("plant", "--ros-args", "-p", "q0:=[0.0, 0.0, 0.0, 0.0]", "-p", "stop_tick:=10",
                   "-p", "start_timeout_s:=3.0", "-p", "record:=true")
    assert p.wait(timeout=60) == 1, log.read_text(errors="replace")
    assert "TimeoutError" in log.read_text(errors="replace")
    deadline = time.monotonic() + 10   # acknowledged before the plant exited: wait until the recorder wrote it
    while _recovered_counts(bag, tmp_path).get(c.TOPIC_DIAGNOSTICS, 0) < 1 and time.monotonic() < deadline:
        time.sleep(0.2)
    os.kill(rec.pid, signal.SIGINT)
    assert rec.wait(timeout=15) == 0
    statuses = _bag_statuses(bag)
    assert [st.name for _, st in statuses] == ["scara_plant"], (statuses, log.read_text(errors="replace"),
                                                                 rec_log.read_text(errors="replace"))
    (tick, st), = statuses
    assert st.level == 2 and st.message.startswith("TimeoutError: /scara/sensors: subscribers not ready")
    assert tick == 0                                            # the tick it was computing: sensors 0


RECORDED = (c.TOPIC_SENSORS, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT, c.TOPIC_DIAGNOSTICS)


def _recovered_counts(bag: Path, tmp: Path) -> dict[str, int]:
    """Messages per topic of the recorder's bag so far (a copy rebuilt from its flushed chunks)."""
    from scara_record.bag import recover_bag

    snap, rebuilt = tmp / "snap", tmp / "rebuilt"
    for d in (snap, rebuilt):
        shutil.rmtree(d, ignore_errors=True)
    snap.mkdir()
    for f in bag.glob("*.mcap"):
        shutil.copyfile(f, snap / f.name)
    try:
        return recover_bag(snap, rebuilt)
    except (ValueError, OSError):
        return {}


def test_graph_started_by_hand_with_a_params_file_and_recorded_subset(spawn, tmp_path):
    """scripts/record with a topic subset, then the four nodes by hand from one params file (``/**``:
    record and start_timeout_s; the plant in q0 + stop_tick mode with the job's start, stop and payload):
    the recorded topics equal the in-process engine's, message by message, from tick 0."""
    from rosbags.rosbag2 import Reader
    from scara_engine.inprocess import run_inprocess
    from scara_main.controller import from_job_file

    stop = 400
    _, plan, _ = from_job_file(JOB)
    q0 = ", ".join(repr(float(q)) for q in plan.q_start)
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    record: true\n    start_timeout_s: 60.0\n"
        f"/scara_main:\n  ros__parameters:\n    job: {JOB}\n    stop_tick: {stop}\n"
        f"/scara_axis:\n  ros__parameters:\n    job: {JOB}\n"
        f"/scara_plant:\n  ros__parameters:\n    q0: [{q0}]\n    stop_tick: {stop}\n"
        f"    payload_kg: {plan.payload_at(0.0)!r}\n")
    ref = run_inprocess(JOB, out_dir=tmp_path / "ref", progress=False, end_tick=stop)
    with Reader(ref.bag) as r:
        want_counts = {conn.topic: conn.msgcount for conn in r.connections if conn.topic in RECORDED}
    bag = tmp_path / "bag"
    rec, rec_log = spawn("--out", str(bag), *RECORDED, script=RECORD)
    _wait_for(rec_log, rec, ("recording",))
    nodes = {n: spawn(n, "--ros-args", "--params-file", str(params)) for n in ("main", "axis", "servo", "plant")}
    deadline = time.monotonic() + 120     # the graph runs to stop_tick and idles; the recorder flushes when idle
    while _recovered_counts(bag, tmp_path) != want_counts and time.monotonic() < deadline:
        for n, (p, log) in nodes.items():
            assert p.poll() is None, f"{n} ended early: {log.read_text(errors='replace')}"
        time.sleep(0.5)
    os.kill(rec.pid, signal.SIGINT)
    assert rec.wait(timeout=15) == 0, rec_log.read_text(errors="replace")
    for n, (p, log) in nodes.items():
        assert p.poll() is None, f"{n} ended early: {log.read_text(errors='replace')}"
        os.kill(p.pid, signal.SIGINT)
    for p, log in nodes.values():
        assert p.wait(timeout=15) == 0, log.read_text(errors="replace")

    def raw(path: Path) -> dict[str, list[tuple[int, bytes]]]:
        out: dict[str, list[tuple[int, bytes]]] = {}
        with Reader(path) as r:
            for conn, t, data in r.messages():
                if conn.topic in RECORDED:
                    out.setdefault(conn.topic, []).append((t, bytes(data)))
        return {k: sorted(v) if k == c.TOPIC_DIAGNOSTICS else v for k, v in out.items()}

    with Reader(bag) as r:
        assert {conn.topic for conn in r.connections} == set(RECORDED)      # the subset, nothing else
    got, want = raw(bag), raw(ref.bag)
    assert sorted(got) == sorted(RECORDED)
    for topic in RECORDED:
        assert got[topic] == want[topic], topic
