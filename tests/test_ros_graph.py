"""The ROS 2 graph (run_ros): equal to the in-process engine and to itself, message by message.

Each run_ros call takes its own ROS_DOMAIN_ID (lock file) with discovery LOCALHOST, every
wait is bounded (timeout_s), and the fixture kills leftovers by PID even if a test fails.
"""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import expected_counts, run_ros
from scara_common import msgfields as wire
from scara_common import records as c
from scara_common.params import DEFAULT_PATH, load_robot
from scara_common.timebase import TICK_NS
from scara_design.summary import summarize_run
from scara_engine.inprocess import run_inprocess
from scara_record import cdr as messages

pytestmark = pytest.mark.ros

JOB = Path(__file__).parent / "data" / "ros_short.yaml"
STOP = 600        # 0.12 s: 8 setpoints, payload 1 kg, diagnostics at 0 and 500


def _raw(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as r:
        for conn in r.connections:
            out.setdefault(conn.topic, [])
        for conn, t, data in r.messages():
            out[conn.topic].append((t, bytes(data)))
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    pids: list[int] = []
    results = []
    try:
        ref = run_inprocess(JOB, out_dir=tmp_path_factory.mktemp("inproc"), progress=False, end_tick=STOP)
        summarize_run(ref)
        for i in range(2):
            r = run_ros(JOB, None, tmp_path_factory.mktemp(f"ros{i}"), progress=False, stop_tick=STOP, timeout_s=90)
            pids += r.pids.values()
            results.append(r)
        yield ref, results
    finally:
        for pid in pids:       # nothing should be left; kill by PID if it is
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _by_topic(raw):
    # /diagnostics has four publishers: same-stamp arrays arrive in any order -> compare sorted
    return {t: sorted(m) if t == c.TOPIC_DIAGNOSTICS else m for t, m in raw.items()}


def test_runs_complete(runs):
    _, results = runs
    for r in results:
        assert r.returncode == 0, r.message
        assert r.failed_node is None and not r.interrupted
        assert r.summary["engine"] == "ros" and r.summary["end_tick"] == STOP


def test_ros_equals_inprocess_message_by_message(runs):
    ref, results = runs
    a = _by_topic(_raw(ref.bag))
    b = _by_topic(_raw(results[0].bag))
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        for i, (x, y) in enumerate(zip(a[topic], b[topic], strict=True)):
            assert x == y, f"{topic}: message {i} differs (log time {x[0]} vs {y[0]})"


def test_ros_run_to_run_identical(runs):
    _, (r1, r2) = runs
    assert _by_topic(_raw(r1.bag)) == _by_topic(_raw(r2.bag))


def test_counts_and_stamps_follow_the_multirate_schedule(runs):
    _, results = runs
    raw = _raw(results[0].bag)
    periods = {c.TOPIC_SENSORS: 1, c.TOPIC_PWM: 1, c.TOPIC_CLOCK: 5, c.TOPIC_JOINT_STATES: 5,
               c.TOPIC_MOTOR_STATES: 5, c.TOPIC_CURRENT_COMMAND: 5, c.TOPIC_SPEED_COMMAND: 8,
               c.TOPIC_SETPOINT: 80, c.TOPIC_PAYLOAD: 80, c.TOPIC_DESIRED: 80}
    for topic, p in periods.items():
        stamps = [t for t, _ in raw[topic]]
        assert stamps == [k * TICK_NS for k in range(0, STOP + 1, p)], topic     # no gaps, in order
    # diagnostics: plant, servo at 0 and 500; axis at 0 (lcm 8, 500 = 1000); main at 0 (lcm 80, 500 = 2000)
    assert sorted(t for t, _ in raw[c.TOPIC_DIAGNOSTICS]) == [0, 0, 0, 0, 500 * TICK_NS, 500 * TICK_NS]
    assert [t for t, _ in raw[c.TOPIC_ROBOT_DESCRIPTION]] == [0]
    counts = {t: len(m) for t, m in raw.items()}
    assert counts == expected_counts(STOP, 1280)


def test_no_process_left_behind(runs):
    _, results = runs
    for r in results:
        assert set(r.pids) == {"recorder", "main", "axis", "servo", "plant"}
        assert not [n for n, pid in r.pids.items() if _alive(pid)]


def test_a_dying_node_is_named_and_the_bag_stays_readable(tmp_path):
    r = run_ros(JOB, None, tmp_path, pwm_mode="bogus", progress=False, stop_tick=STOP, timeout_s=60)
    try:
        assert r.returncode == 1 and r.failed_node == "plant", r.message
        assert "plant" in r.message
        assert (r.bag / "metadata.yaml").exists()
        assert r.summary["faults"] and r.summary["interrupted"]
        with Reader(r.bag) as reader:
            assert {conn.topic for conn in reader.connections} >= {c.TOPIC_SENSORS, c.TOPIC_PWM}
    finally:
        for pid in r.pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert not [n for n, pid in r.pids.items() if _alive(pid)]


# ---------------------------------------------------------------- a protection trip, both engines

FE_LIMIT = 300    # counts: far below the normal lag of this move (A, B trip while accelerating)


@pytest.fixture(scope="module")
def fault_runs(tmp_path_factory):
    """ros_short on a robot file whose A/B following-error limit is tiny: in-process and ROS."""
    d = tmp_path_factory.mktemp("fault")
    text = DEFAULT_PATH.read_text()
    robot = d / "robot_fe.yaml"
    robot.write_text(re.sub(r"following_error_limit_counts: \[\s*\d+,\s*\d+,",
                            f"following_error_limit_counts: [{FE_LIMIT}, {FE_LIMIT},", text, count=1))
    params = load_robot(robot)
    assert params.protection.following_error_limit_counts[:2] == (FE_LIMIT, FE_LIMIT)
    ref = run_inprocess(JOB, params=params, out_dir=d / "inproc", progress=False, end_tick=STOP, robot_file=robot)
    summarize_run(ref)
    r = run_ros(JOB, robot, d / "ros", progress=False, stop_tick=STOP, timeout_s=90)
    try:
        yield ref, r
    finally:
        for pid in r.pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_fault_run_is_identical_in_both_engines(fault_runs):
    ref, r = fault_runs
    assert r.returncode == 0, r.message
    a, b = _by_topic(_raw(ref.bag)), _by_topic(_raw(r.bag))
    assert sorted(a) == sorted(b)
    for topic in a:
        assert a[topic] == b[topic], topic
    fa, fb = ref.summary["faults"], r.summary["faults"]
    assert fa and fa == fb and ref.summary["tripped"] and r.summary["tripped"]


def test_fault_trips_the_axis_disables_the_servo_and_is_reported_at_once(fault_runs):
    ref, _ = fault_runs
    faults = ref.summary["faults"]
    first = faults[0]
    assert (first["unit"], first["kind"]) == ("axis", "following_error") and first["axis"] in ("A", "B")
    assert int(first["values"]["limit_counts"]) == FE_LIMIT
    assert int(first["values"]["following_error_counts"]) > FE_LIMIT
    k_trip = first["tick"]
    assert k_trip % 8 == 0 and 0 < k_trip < STOP
    ts = messages.typestore()
    raw = _raw(ref.bag)
    # speed command: enabled (effort 1) before the trip, disabled with code 0 from the trip on
    for _t, data in raw[c.TOPIC_SPEED_COMMAND]:
        m = wire.decode_speed_command(messages.from_rosbags(ts.deserialize_cdr(data, wire.JOINT_STATE)))
        if m.tick < k_trip:
            assert m.enabled
        else:
            assert not m.enabled and m.da_code == (0, 0, 0, 0), m.tick
    # PWM off (one interval, every bridge freewheeling) from the trip tick on
    for _t, data in raw[c.TOPIC_PWM]:
        s = wire.decode_pwm(messages.from_rosbags(ts.deserialize_cdr(data, wire.JOINT_TRAJECTORY)))
        if s.tick >= k_trip:
            assert s.states == ((0, 0, 0, 0),), s.tick
    # diagnostics of the trip tick (off the 500-tick grid): axis tripped, servo disabled, level ERROR
    at_trip = {}
    for _t, data in raw[c.TOPIC_DIAGNOSTICS]:
        tick, statuses = wire.decode_diagnostics(messages.from_rosbags(ts.deserialize_cdr(data, wire.DIAGNOSTIC_ARRAY)))
        if tick == k_trip:
            for st in statuses:
                at_trip[st.name] = st
    assert set(at_trip) == {wire.NODE_AXIS, wire.NODE_SERVO}
    assert all(st.level == wire.LEVEL_ERROR for st in at_trip.values())
    assert dict(at_trip[wire.NODE_SERVO].values)["state"] == "disabled"
    assert len(raw[c.TOPIC_DIAGNOSTICS]) == expected_counts(STOP, 1280)[c.TOPIC_DIAGNOSTICS] + 2
