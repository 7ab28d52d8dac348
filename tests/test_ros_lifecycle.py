"""Managed bring-up (docs/ros.md "Managed bring-up", docs/faults.md "Fault reset"): the block nodes are
ROS 2 lifecycle nodes; nothing runs (nothing drives the motors) before every node of a process is
active; deactivate switches the servo's PWM off without losing state and activate switches it on
again; a tripped protection is cleared by ``~/reset_fault`` (std_srvs/Trigger) once its cause is
gone and the run goes on; transitions and resets after the start are in the bag (/diagnostics).
Each test takes its own ROS domain, bounds every wait and kills its processes by PID.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import DomainLock, ros_env, run_ros
from scara_bringup.lifecycle import Client
from scara_common import msgfields as wire
from scara_common import records as c
from scara_record import cdr
from scara_ros.qos import CONTROL
from scara_ros.rclpy_msgs import cdr_stamp_tick, topic_class
from testkit import alive as _alive

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "tests/data/ros_short.yaml"
NODES = ["scara_main", "scara_axis", "scara_servo", "scara_plant"]


@pytest.fixture
def ros_client(monkeypatch):
    """An rclpy client in this process, in a domain of its own (lock), discovery localhost only."""
    lock = DomainLock()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(lock.id))
    rclpy.init(domain_id=lock.id)
    client = Client("scara_lifecycle_test")
    try:
        yield lock, client
    finally:
        client.destroy()
        rclpy.try_shutdown()
        lock.release()


def _spin(node: Node, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def test_bring_up_transitions_and_nothing_runs_before_every_node_is_active(ros_client, tmp_path):
    lock, client = ros_client
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    autostart: false\n"
        f"/scara_main:\n  ros__parameters:\n    job: {SHORT}\n    stop_tick: 600\n"
        f"/scara_axis:\n  ros__parameters:\n    job: {SHORT}\n"
        f"/scara_plant:\n  ros__parameters:\n    job: {SHORT}\n    stop_tick: 600\n")
    log = tmp_path / "all.log"
    p = subprocess.Popen([sys.executable, "-m", "scara_bringup.compose", "all", "--ros-args", "--params-file",
                          str(params)], env=ros_env(lock.id), stdout=log.open("wb"), stderr=subprocess.STDOUT,
                         start_new_session=True)
    got: dict[str, list[int]] = {c.TOPIC_SENSORS: [], c.TOPIC_PWM: []}
    for topic, ticks in got.items():
        client.node.create_subscription(topic_class(topic), topic, lambda d, t=ticks: t.append(cdr_stamp_tick(d)),
                                        CONTROL, raw=True)
    try:
        assert client.wait(NODES, 60.0) == [], log.read_text()
        assert [client.state(n) for n in NODES] == ["unconfigured"] * 4
        assert client.change(NODES, "configure", 30.0) == dict.fromkeys(NODES, True), log.read_text()
        assert [client.state(n) for n in NODES] == ["inactive"] * 4
        _spin(client.node, 1.0)
        assert got == {c.TOPIC_SENSORS: [], c.TOPIC_PWM: []}         # configured: nothing runs
        assert client.change(NODES[:3], "activate", 30.0) == dict.fromkeys(NODES[:3], True)
        _spin(client.node, 1.0)
        assert got == {c.TOPIC_SENSORS: [], c.TOPIC_PWM: []}         # the plant is not active yet
        assert client.change(NODES[3:], "activate", 30.0) == {"scara_plant": True}
        deadline = time.monotonic() + 30.0
        while len(got[c.TOPIC_PWM]) < 601 and time.monotonic() < deadline:
            rclpy.spin_once(client.node, timeout_sec=0.05)
        assert got[c.TOPIC_SENSORS] == list(range(601)) and got[c.TOPIC_PWM] == list(range(601))
        assert [client.state(n) for n in NODES] == ["active"] * 4
        # deactivate keeps the node (inactive), activate again; cleanup is refused once the run has started
        assert client.change(["scara_servo"], "deactivate") == {"scara_servo": True}
        assert client.state("scara_servo") == "inactive"
        assert client.change(["scara_servo"], "cleanup") == {"scara_servo": False}
        assert client.state("scara_servo") == "inactive"
        assert client.change(["scara_servo"], "activate") == {"scara_servo": True}
        assert client.state("scara_servo") == "active"
        assert client.change(NODES, "shutdown", 30.0) == dict.fromkeys(NODES, True)
        assert p.wait(timeout=30) == 0, log.read_text()      # every node finalized: the process ends
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def test_a_refused_parameter_fails_configure_and_the_node_stays_unconfigured(ros_client, tmp_path):
    lock, client = ros_client
    log = tmp_path / "plant.log"
    p = subprocess.Popen([sys.executable, "-m", "scara_bringup.compose", "plant", "--ros-args", "-p",
                          "autostart:=false", "-p", f"job:={SHORT}", "-p", "pwm_mode:=sideways"], env=ros_env(lock.id),
                         stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert client.wait(["scara_plant"], 60.0) == []
        assert client.change(["scara_plant"], "configure") == {"scara_plant": False}
        assert client.state("scara_plant") == "unconfigured"
        assert "parameter 'pwm_mode': must be one of" in log.read_text()
        assert p.poll() is None                              # still up, for a corrected configure
    finally:
        p.kill()
        p.wait(timeout=10)


def _diag(bag: Path) -> list[tuple[int, wire.DiagStatus]]:
    out = []
    with Reader(bag) as r:
        for conn, _, data in r.messages():
            if conn.topic == c.TOPIC_DIAGNOSTICS:
                tick, statuses = wire.decode_diagnostics(cdr.from_rosbags(cdr.deserialize(data, conn.msgtype)))
                out += [(tick, s) for s in statuses]
    return sorted(out, key=lambda x: x[0])


def _pwm(bag: Path) -> dict[int, c.PwmSchedule]:
    out = {}
    with Reader(bag) as r:
        for conn, _, data in r.messages():
            if conn.topic == c.TOPIC_PWM:
                s = wire.decode_pwm(cdr.from_rosbags(cdr.deserialize(data, conn.msgtype)))
                out[s.tick] = s
    return out


def _clock(progress: Path) -> int:
    try:
        return int(json.loads(progress.read_text()).get("clock_tick", -1))
    except (OSError, ValueError):
        return -1


def _wait_clock(progress: Path, tick: int, th: threading.Thread, timeout_s: float = 60.0) -> int:
    deadline = time.monotonic() + timeout_s
    while (k := _clock(progress)) < tick:
        assert time.monotonic() < deadline and th.is_alive(), f"the run did not reach tick {tick} (at {k})"
        time.sleep(0.02)
    return k


def test_deactivate_keeps_state_and_a_fault_reset_clears_a_trip_and_the_run_goes_on(ros_client, tmp_path):
    """Lockstep, every node its own process: the servo deactivated mid-motion gives PWM off (no fault),
    activated again drives the motors again; the servo stopped (SIGSTOP) trips the plant's PWM
    watchdog; the reset is refused while the PWM is missing and clears the trip once it is back; the
    run completes; the bag holds the transitions and the reset as /diagnostics statuses."""
    lock, client = ros_client
    job = tmp_path / "job.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 1.0"))
    out = tmp_path / "run"
    res: list = []
    watchdogs = {"plant": {"watchdog_timeout_s": 0.3}, "servo": {"watchdog_timeout_s": 0.0}}
    th = threading.Thread(target=lambda: res.append(run_ros(
        job, None, out, progress=False, stop_tick=4000, timeout_s=240, domain_id=lock.id, stall_timeout_s=30,
        handle_signals=False, node_params=watchdogs)), daemon=True)
    lock.release()   # run_ros takes the domain; this process joins it as a client
    th.start()
    progress = out / "recorder_progress.json"
    pids: dict[str, int] = {}
    try:
        k0 = _wait_clock(progress, 100, th, 120.0)
        assert client.wait(NODES, 30.0) == []
        assert client.change(["scara_servo"], "deactivate") == {"scara_servo": True}
        k1 = _wait_clock(progress, _clock(progress) + 150, th)
        assert client.state("scara_servo") == "inactive"
        assert client.change(["scara_servo"], "activate") == {"scara_servo": True}
        _wait_clock(progress, k1 + 300, th)
        pids = json.loads((out / "pids.json").read_text())
        os.kill(pids["servo"], signal.SIGSTOP)
        deadline = time.monotonic() + 20
        while "bridges off (freewheel)" not in (out / "logs/plant.log").read_text(errors="replace"):
            assert time.monotonic() < deadline, "the plant's PWM watchdog did not trip"
            time.sleep(0.05)
        ok, message = client.reset("scara_plant")
        assert ok is False and "has not arrived" in message, message    # its cause is still there
        os.kill(pids["servo"], signal.SIGCONT)
        deadline = time.monotonic() + 20
        while not ok:
            assert time.monotonic() < deadline, f"the reset was refused: {message}"
            time.sleep(0.05)
            ok, message = client.reset("scara_plant")
        assert "plant watchdog" in message
        th.join(240)
        assert not th.is_alive()
    finally:
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGCONT)
        th.join(60)
    r = res[0]
    assert r.returncode == 0, r.message                                  # the run went on to its end
    assert k0 >= 100
    diag = _diag(r.bag)
    servo = [(k, dict(s.values), s) for k, s in diag if s.name == "scara_servo"]
    off = [k for k, v, _ in servo if v.get("lifecycle") == "inactive"]
    on = [k for k, v, _ in servo if v.get("lifecycle") == "active"]
    assert len(off) == 1 and len(on) == 1 and off[0] < on[0], servo
    inactive = next(s for k, v, s in servo if v.get("lifecycle") == "inactive")
    assert inactive.level == 0 and dict(inactive.values)["state"] == "inactive"   # no fault
    active = next(v for k, v, _ in servo if v.get("lifecycle") == "active")
    assert active["state"] == "ok" and int(active["tick"]) == on[0] - 1          # its state kept: ticks go on
    pwm = _pwm(r.bag)
    assert sorted(pwm) == list(range(4001))
    between = [pwm[k] for k in range(off[0] + 1, on[0])]
    assert between and all(set(sum(map(tuple, s.states), ())) == {0} for s in between)    # PWM off
    after = [pwm[k] for k in range(on[0] + 1, on[0] + 200)]
    assert any(set(sum(map(tuple, s.states), ())) != {0} for s in after)      # the motors are driven again
    plant = [(k, dict(s.values), s) for k, s in diag if s.name == "scara_plant"]
    tripped = [k for k, v, s in plant if v.get("fault[0].kind") == "watchdog"]
    reset = [(k, v) for k, v, _ in plant if "reset" in v]
    assert tripped and len(reset) == 1 and reset[0][0] > tripped[0], plant
    assert reset[0][1]["state"] == "ok" and "plant watchdog" in reset[0][1]["reset"]
    assert [v["state"] for k, v, _ in plant if k > reset[0][0]] and \
        all(v["state"] == "ok" for k, v, _ in plant if k > reset[0][0])
    assert r.summary["end_tick"] == 4000 and not r.summary["interrupted"]
    assert not [n for n, pid in r.pids.items() if _alive(pid)]


def test_real_time_deadline_trip_is_cleared_once_the_pwm_is_in_time_again(ros_client, tmp_path):
    """Real time, every node its own process: the servo stopped (SIGSTOP) makes the plant (the time
    master) miss its PWM deadlines until its protection trips; the reset is refused while the PWM is
    missing, accepted once the servo is back in time; the run goes on to its end."""
    lock, client = ros_client
    job = tmp_path / "job.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 1.0"))
    out = tmp_path / "run"
    res: list = []
    delays = {"servo.speed_command": 40, "plant.pwm": 20}     # what the separate graph meets (test_ros_realtime)
    th = threading.Thread(target=lambda: res.append(run_ros(
        job, None, out, progress=False, stop_tick=4000, timeout_s=240, domain_id=lock.id, stall_timeout_s=30,
        handle_signals=False, delays=delays, realtime=True, rtf=0.1)), daemon=True)
    lock.release()   # run_ros takes the domain; this process joins it as a client
    th.start()
    progress = out / "recorder_progress.json"
    pids: dict[str, int] = {}
    try:
        _wait_clock(progress, 1000, th, 120.0)
        pids = json.loads((out / "pids.json").read_text())
        os.kill(pids["servo"], signal.SIGSTOP)
        deadline = time.monotonic() + 20
        while "too many deadline misses" not in (out / "logs/plant.log").read_text(errors="replace"):
            assert time.monotonic() < deadline, "the plant's deadline protection did not trip"
            time.sleep(0.02)
        ok, message = client.reset("scara_plant")
        assert ok is False and "missed their deadline" in message, message    # its cause is still there
        os.kill(pids["servo"], signal.SIGCONT)
        deadline = time.monotonic() + 20
        while not ok:
            assert time.monotonic() < deadline, f"the reset was refused: {message}"
            time.sleep(0.05)
            ok, message = client.reset("scara_plant")
        assert "plant deadline" in message
        th.join(240)
        assert not th.is_alive()
    finally:
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGCONT)
        th.join(60)
    r = res[0]
    assert r.returncode == 0, r.message
    plant = [(k, dict(s.values)) for k, s in _diag(r.bag) if s.name == "scara_plant"]
    tripped = [k for k, v in plant if v.get("fault[0].kind") == "deadline"]
    reset = [k for k, v in plant if "reset" in v]
    assert tripped and len(reset) == 1 and reset[0] > tripped[0], plant
    assert all(v["state"] == "ok" for k, v in plant if k > reset[0])
    assert not [n for n, pid in r.pids.items() if _alive(pid)]
