"""``scripts/simulate`` through the command line: no arguments (the default job on the default engine,
with its report), and ``--pwm``, ``--robot``, ``--external-plant`` reaching the run they name.

Each run is compared with the in-process engine given the same inputs (the reference the graph
reproduces message by message), so a flag that does not arrive shows up as a different bag.
ROS runs take their own ROS_DOMAIN_ID (the driver's, for the external plant) with LOCALHOST
discovery; every wait is bounded; whatever a test started is killed by PID at teardown.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.cli import default_job
from scara_bringup.launcher import PIDS_FILE, DomainLock, expected_counts, ros_env
from scara_common import records as c
from scara_common.params import DEFAULT_PATH, load_robot
from scara_common.timebase import TICK_NS
from scara_design import report
from scara_design.summary import summarize_run
from scara_engine.compiled import run_compiled
from scara_engine.inprocess import run_inprocess
from scara_main.controller import from_job_file

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ROOT / "scripts" / "simulate"
HERE = Path(__file__).parent
SHORT = HERE / "data" / "ros_short.yaml"
FE_LIMIT = 300    # counts: ros_short trips the A/B following error while accelerating
FIGURES = ("final_tcp_error_mm", "final_joint_error", "max_following_error_pulses", "peak_motor_torque_nm",
           "rms_motor_torque_nm", "peak_joint_speed", "faults", "tripped", "end_tick", "message_counts")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (ProcessLookupError, OSError):
        return False


@pytest.fixture
def cleanup():
    """Run directories and processes to remove / kill (by PID) at teardown."""
    dirs: list[Path] = []
    procs: list[subprocess.Popen] = []
    yield dirs, procs
    for d in dirs:
        pids = d / PIDS_FILE
        if pids.is_file():
            for pid in json.loads(pids.read_text()).values():
                if _alive(pid):
                    os.kill(pid, signal.SIGKILL)
        shutil.rmtree(d, ignore_errors=True)
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def _simulate(*args: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    if env is None:
        env = dict(os.environ)
        env.pop("ROS_DOMAIN_ID", None)
    return subprocess.run([str(SIMULATE), *args], env=env, capture_output=True, text=True, timeout=timeout)


def _raw(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log ns, bytes)]; /diagnostics sorted (four publishers: same-stamp arrays in any order)."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as r:
        for conn, t, data in r.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    return {k: sorted(v) if k == c.TOPIC_DIAGNOSTICS else v for k, v in out.items()}


def _fe_robot(d: Path) -> Path:
    robot = d / "robot_fe.yaml"
    robot.write_text(re.sub(r"following_error_limit_counts: \[\s*\d+,\s*\d+,",
                            f"following_error_limit_counts: [{FE_LIMIT}, {FE_LIMIT},", DEFAULT_PATH.read_text(),
                            count=1))
    assert load_robot(robot).protection.following_error_limit_counts[:2] == (FE_LIMIT, FE_LIMIT)
    return robot


# ------------------------------------------------------------------ no arguments


@pytest.mark.ros
def test_simulate_without_arguments_runs_fig8_on_the_graph_and_writes_the_report(cleanup, tmp_path):
    r = _simulate(timeout=400)
    m = re.search(r"^run: (.+)$", r.stderr, re.M)
    if m:
        cleanup[0].append(Path(m.group(1)))
    assert r.returncode == 0, r.stderr[-3000:]
    out = Path(m.group(1))
    assert out.parent == ROOT / "runs" and out.name.startswith("fig8-ros-")      # the documented default out
    s = json.loads((out / "summary.json").read_text())
    _, _, main = from_job_file(default_job())
    assert s["engine"] == "ros" and s["job"] == str(default_job()) and s["pwm_mode"] == "switched"
    assert s["interrupted"] is False and s["end_tick"] == main.end_tick and s["faults"] == []
    ref = run_compiled(default_job(), out_dir=tmp_path / "ref", progress=False)
    want = summarize_run(ref)
    for key in FIGURES:
        assert s[key] == want[key], key
    # the report: every plot, embedded in one page, named on stderr, summary in stdout
    index = out / "report" / "index.html"
    assert f"report: {index}" in r.stderr and "final_tcp_error_mm" in r.stdout
    html = index.read_text()
    assert html.count("data:image/png;base64,") == len(report.PLOTS)
    for name in report.PLOTS:
        assert (out / "report" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [n for n, pid in json.loads((out / PIDS_FILE).read_text()).items() if _alive(pid)]


# ------------------------------------------------------------------ --pwm and --robot


@pytest.mark.ros
def test_pwm_and_robot_flags_reach_the_graph(cleanup, tmp_path):
    robot = _fe_robot(tmp_path)
    out = tmp_path / "ros"
    cleanup[0].append(out)
    r = _simulate(str(SHORT), "--engine", "ros", "--pwm", "averaged", "--robot", str(robot), "--out", str(out),
                  "--no-report", "--no-progress")
    assert r.returncode == 0, r.stderr[-3000:]
    ref = run_inprocess(SHORT, params=load_robot(robot), out_dir=tmp_path / "ref", mode="averaged", progress=False,
                        robot_file=robot)
    want = summarize_run(ref)
    s = json.loads((out / "summary.json").read_text())
    assert s["pwm_mode"] == "averaged" and s["robot_file"] == str(robot)
    assert s["tripped"] and s["faults"][0]["kind"] == "following_error"     # the robot file's tiny limit
    assert _raw(out / "bag") == _raw(ref.bag)                                 # message by message
    for key in FIGURES:
        assert s[key] == want[key], key


def test_pwm_and_robot_flags_reach_the_inprocess_engine(tmp_path):
    robot = _fe_robot(tmp_path)
    out = tmp_path / "cli"
    r = _simulate(str(SHORT), "--engine", "inprocess", "--pwm", "averaged", "--robot", str(robot), "--out", str(out),
                  "--no-report", "--no-progress")
    assert r.returncode == 0, r.stderr[-3000:]      # a protection trip is not a failed run
    ref = run_inprocess(SHORT, params=load_robot(robot), out_dir=tmp_path / "ref", mode="averaged", progress=False,
                        robot_file=robot)
    want = summarize_run(ref)
    s = json.loads((out / "summary.json").read_text())
    assert s["engine"] == "inprocess" and s["pwm_mode"] == "averaged" and s["robot_file"] == str(robot)
    assert s["tripped"] and s["faults"] == want["faults"]
    assert (out / "robot.yaml").read_text() == robot.read_text()              # the run's robot file, kept
    assert _raw(out / "bag") == _raw(ref.bag)
    for key in FIGURES:
        assert s[key] == want[key], key


# ------------------------------------------------------------------ --external-plant


def test_external_plant_needs_the_drivers_domain(tmp_path):
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    out = tmp_path / "x"
    r = _simulate(str(SHORT), "--engine", "ros", "--external-plant", "--out", str(out), env=env, timeout=60)
    assert r.returncode == 2 and "--external-plant: set ROS_DOMAIN_ID" in r.stderr
    assert not out.exists()


@pytest.mark.ros
def test_external_plant_through_the_command_line(cleanup, tmp_path):
    """A driver in domain N (tests/ros_rigid_driver.py); ``ROS_DOMAIN_ID=N scripts/simulate --external-plant``
    runs the controllers against it: every controller output, the driver's sensors, no plant of ours."""
    _, plan, main = from_job_file(SHORT)
    stop = main.end_tick
    probe = DomainLock()
    domain = probe.id
    probe.release()
    driver = subprocess.Popen([sys.executable, str(HERE / "ros_rigid_driver.py"), str(stop),
                               *(repr(float(q)) for q in plan.q_start)], env=ros_env(domain),
                              stdout=(tmp_path / "driver.log").open("wb"), stderr=subprocess.STDOUT,
                              start_new_session=True)
    cleanup[1].append(driver)
    out = tmp_path / "run"
    cleanup[0].append(out)
    r = _simulate(str(SHORT), "--engine", "ros", "--external-plant", "--out", str(out), "--no-report",
                  "--no-progress", env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
    assert r.returncode == 0, r.stderr[-3000:] + (tmp_path / "driver.log").read_text()[-2000:]
    assert driver.poll() is None                        # the driver is not ours to stop
    with Reader(out / "bag") as reader:
        counts = {conn.topic: conn.msgcount for conn in reader.connections}
        stamps = [t for conn, t, _ in reader.messages() if conn.topic == c.TOPIC_PWM]
    want = expected_counts(stop, stop, external_plant=True)
    assert {t: counts.get(t, 0) for t in want} == want
    assert stamps == [k * TICK_NS for k in range(stop + 1)]
    assert counts.get(c.TOPIC_JOINT_STATES, 0) == 0 and counts.get(c.TOPIC_ROBOT_DESCRIPTION, 0) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["engine"] == "ros" and s["interrupted"] is False and s["end_tick"] == stop
