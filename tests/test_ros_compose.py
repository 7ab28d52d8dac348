"""Composition: any set of the nodes in one process, each still its own ROS node, the same bag.

The composed runs (servo+plant in one process; all four in one) record the messages of the
in-process engine, topic by topic, byte for byte (the separate-process run is checked against it in
test_ros_graph.py); a composed process that dies is reported by the names of all its nodes.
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
from scara_bringup.compose import parse_group
from scara_bringup.launcher import process_groups, run_ros
from scara_common import msgfields as wire
from scara_common import records as c
from scara_engine.inprocess import run_inprocess
from scara_record import cdr

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "tests/data/ros_short.yaml"
STOP = 600


def _by_topic(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as r:
        for conn, t, data in r.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    out[c.TOPIC_DIAGNOSTICS] = sorted(out.get(c.TOPIC_DIAGNOSTICS, []))   # nodes publish them independently
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    r = run_inprocess(JOB, out_dir=tmp_path_factory.mktemp("inproc"), progress=False, end_tick=STOP)
    return _by_topic(r.bag)


@pytest.mark.parametrize("compose", [[("servo", "plant")], [("main", "axis", "servo", "plant")]],
                         ids=["servo+plant", "all"])
def test_composed_run_records_the_in_process_bag(reference, tmp_path, compose):
    r = run_ros(JOB, None, tmp_path / "run", progress=False, stop_tick=STOP, timeout_s=90, compose=compose)
    try:
        assert r.returncode == 0, r.message
        name = "+".join(compose[0])
        assert name in r.pids and set(r.groups[name]) == set(compose[0])   # one process for the group
        got = _by_topic(r.bag)
        assert sorted(got) == sorted(reference)
        for topic in reference:
            assert got[topic] == reference[topic], topic
        # every node of the group is its own ROS node: its own /diagnostics status name
        names = {s.name for _, data in got[c.TOPIC_DIAGNOSTICS]
                 for s in wire.decode_diagnostics(cdr.from_rosbags(cdr.deserialize(data, wire.DIAGNOSTIC_ARRAY)))[1]}
        assert names == {"scara_main", "scara_axis", "scara_servo", "scara_plant"}
    finally:
        assert not [n for n, pid in r.pids.items() if _alive(pid)]


@pytest.mark.parametrize("compose", [[], [("main", "axis", "servo", "plant")]], ids=["separate", "all"])
def test_the_python_host_records_the_in_process_bag(reference, tmp_path, compose):
    """The blocks' Python faces (what ``ros2 run scara_servo scara_servo`` starts) record the same bag
    as the compiled host, alone or composed."""
    r = run_ros(JOB, None, tmp_path / "run", progress=False, stop_tick=STOP, timeout_s=120, compose=compose,
                host="python")
    try:
        assert r.returncode == 0, r.message
        got = _by_topic(r.bag)
        assert sorted(got) == sorted(reference)
        for topic in reference:
            assert got[topic] == reference[topic], topic
    finally:
        assert not [n for n, pid in r.pids.items() if _alive(pid)]


@pytest.mark.parametrize("compose", [[], [("servo", "plant")]], ids=["separate", "drive"])
def test_link_delays_record_the_in_process_bag_with_the_same_delays(tmp_path, compose):
    """The receiving nodes' ``link_delay_ticks`` (set by run_ros(delays=...)) delay the commands as the
    in-process engine does: the bags are equal topic by topic."""
    delays = {"plant.pwm": 2, "servo.speed_command": 3}
    ref = _by_topic(run_inprocess(JOB, out_dir=tmp_path / "inproc", progress=False, end_tick=STOP,
                                  delays=delays).bag)
    r = run_ros(JOB, None, tmp_path / "run", progress=False, stop_tick=STOP, timeout_s=120, compose=compose,
                delays=delays)
    try:
        assert r.returncode == 0, r.message
        got = _by_topic(r.bag)
        assert sorted(got) == sorted(ref)
        for topic in ref:
            assert got[topic] == ref[topic], topic
    finally:
        assert not [n for n, pid in r.pids.items() if _alive(pid)]


def test_a_composed_process_that_dies_is_named_by_all_its_nodes(tmp_path):
    out = tmp_path / "run"
    box: dict = {}
    th = threading.Thread(target=lambda: box.setdefault("r", run_ros(
        JOB, None, out, progress=False, timeout_s=90, compose=[("servo", "plant")], handle_signals=False)))
    th.start()
    try:
        deadline = time.monotonic() + 60
        while not (out / "pids.json").exists() or not (out / "recorder_progress.json").exists():
            assert time.monotonic() < deadline and th.is_alive()
            time.sleep(0.05)
        pids = json.loads((out / "pids.json").read_text())
        while json.loads((out / "recorder_progress.json").read_text()).get("clock_tick", -1) < 100:
            assert time.monotonic() < deadline and th.is_alive()
            time.sleep(0.05)
        os.kill(pids["servo+plant"], signal.SIGKILL)
        th.join(60)
        assert not th.is_alive()
        r = box["r"]
        assert r.returncode == 1 and r.failed_node == "servo+plant", r.message
        assert "servo+plant" in r.message and "killed by SIGKILL" in r.message
        summary = json.loads((out / "summary.json").read_text())
        assert summary["failure"]["node"] == "servo+plant"
        with Reader(r.bag) as rd:     # the bag written so far stays readable
            assert rd.message_count > 0
    finally:
        th.join(30)
        for pid in json.loads((out / "pids.json").read_text()).values() if (out / "pids.json").exists() else ():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_groups_and_their_errors():
    assert parse_group("servo+plant") == ("servo", "plant") == parse_group("plant,servo")
    assert parse_group("all") == ("main", "axis", "servo", "plant")
    with pytest.raises(ValueError, match="unknown node 'pump'"):
        parse_group("servo+pump")
    assert process_groups([("servo", "plant")]) == {"servo+plant": ("servo", "plant"), "main": ("main",),
                                                    "axis": ("axis",)}
    with pytest.raises(ValueError, match="external"):
        process_groups([("servo", "plant")], external_plant=True)
    with pytest.raises(ValueError, match="two groups"):
        process_groups([("servo", "plant"), ("plant", "axis")])


def test_run_node_refuses_an_unknown_group():
    r = subprocess.run([str(ROOT / "scripts/run-node"), "servo+pump"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "unknown node 'pump'" in r.stderr
