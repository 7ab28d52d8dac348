"""scripts/run-node: each node starts, refuses bad parameters clearly, and stops on SIGINT with exit 0."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from scara_bringup.launcher import DomainLock, ros_env

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
RUN_NODE = ROOT / "scripts" / "run-node"
JOB = Path(__file__).parent / "data" / "ros_short.yaml"
UP = ("]: ready", "waiting for the subscribers")


@pytest.fixture
def spawn(tmp_path):
    """Start scripts/run-node in a fresh domain; every process is killed by PID at teardown."""
    lock = DomainLock()
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> tuple[subprocess.Popen, Path]:
        log = tmp_path / f"{len(procs)}.log"
        p = subprocess.Popen([str(RUN_NODE), *args], env=ros_env(lock.id), stdout=log.open("wb"),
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
