"""Real time (docs/ros.md, "Real time"): the graph against the wall clock.

- With every deadline met, the control path of a real-time run is the lockstep run's with the same
  link delays, message for message (here against the compiled engine, which the lockstep graph
  equals: test_ros_compose.py), for the composed drive (servo+plant keeps time) and for separate
  processes (the plant keeps time). The delays are the largest (16 ms) and the clock slow (64 and
  160 ms of slack per command), so a loaded CI machine still meets every deadline; the deadline
  statistics are in summary.json and /diagnostics.
- A controller stopped in real time: the time master runs on, its misses trip the servo after the
  miss budget (a ``deadline`` fault in the bag), and the launcher names the stopped node.
"""

from __future__ import annotations

import os
import signal

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import run_ros
from scara_common import msgfields as wire
from scara_common import records as c
from scara_common.faults import faults_from_status
from scara_engine.compiled import run_compiled
from scara_record import cdr
from test_ros_compose import JOB, _alive, _by_topic
from test_ros_watchdog import Run, long_job, runs  # noqa: F401 - fixtures

pytestmark = pytest.mark.ros

STOP = 600
#: runs of a deadline test: another only when the time master itself fell behind its clock (overruns)
ATTEMPTS = 3
#: the control path: what the blocks exchange and what the plant measures (not /diagnostics, whose
#: real-time statuses carry the wall clock's statistics)
CONTROL_PATH = (c.TOPIC_SENSORS, c.TOPIC_ENCODER, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT,
                c.TOPIC_PAYLOAD, c.TOPIC_CURRENT_COMMAND, c.TOPIC_JOINT_STATES, c.TOPIC_MOTOR_STATES, c.TOPIC_CLOCK)


def _statuses(bag) -> list[tuple[str, dict[str, str]]]:
    out = []
    with Reader(bag) as r:
        for _, _, data in r.messages(connections=[x for x in r.connections if x.topic == c.TOPIC_DIAGNOSTICS]):
            for s in wire.decode_diagnostics(cdr.from_rosbags(cdr.deserialize(data, wire.DIAGNOSTIC_ARRAY)))[1]:
                out.append((s.name, dict(s.values)))
    return out


@pytest.mark.parametrize(("compose", "delays", "rtf"), [
    ([("servo", "plant")], {"servo.speed_command": 80}, 0.25),
    ([], {"servo.speed_command": 80, "plant.pwm": 80}, 0.1),
], ids=["servo+plant", "separate"])
def test_a_real_time_run_that_meets_its_deadlines_records_the_lockstep_control_path(tmp_path, compose, delays, rtf):
    ref = _by_topic(run_compiled(JOB, out_dir=tmp_path / "ref", progress=False, end_tick=STOP, delays=delays).bag)
    for attempt in range(ATTEMPTS):
        r = run_ros(JOB, None, tmp_path / f"rt{attempt}", progress=False, stop_tick=STOP, timeout_s=120,
                    compose=compose, delays=delays, realtime=True, rtf=rtf)
        rt = r.realtime or {}
        if r.returncode != 0 or not rt.get("misses") or not rt.get("overruns"):
            break
        # the machine stalled the time master itself (an overrun: it ran behind its own clock and caught
        # up in a burst), which no delay covers: the precondition "every deadline met" failed, run again
    try:
        assert r.returncode == 0, r.message
        rt = r.summary["realtime"]
        assert rt["misses"] == 0, ({n: (x["misses"], x["late_arrivals"], x["worst_lateness_us"], x["slack_us"])
                                    for n, x in rt["links"].items()}, rt["overruns"], rt["worst_overrun_us"])
        master = "servo+plant" if compose else "plant"
        assert rt["master"] == master and rt["rtf_requested"] == rtf
        remote = {"servo.speed_command", "axis.setpoint", "plant.payload"} | ({"plant.pwm"} if not compose else set())
        assert set(rt["links"]) == remote
        # every sample a receiver used was due once (the start-up in lockstep counts, all hits): the payload
        # and setpoint of every 16 ms period in [0, STOP), the PWM of every plant update its delay lets through
        periods = -(-STOP // 80)
        assert rt["links"]["plant.payload"]["due"] == rt["links"]["axis.setpoint"]["due"] == periods
        if not compose:
            assert rt["links"]["plant.pwm"]["due"] == STOP - delays["plant.pwm"]
        assert sum(rt["links"]["servo.speed_command"]["slack_hist"]["counts"]) == \
            rt["links"]["servo.speed_command"]["due"] > 0
        got = _by_topic(r.bag)
        for topic in CONTROL_PATH:
            assert got[topic] == ref[topic], topic
        # the statuses carry each link's counts
        rt_keys = {k for name, v in _statuses(r.bag) for k in v if k.startswith("rt.")}
        assert "rt.servo.speed_command.misses" in rt_keys and "rt.overruns" in rt_keys
    finally:
        assert not [n for n, pid in r.pids.items() if _alive(pid)]


def test_a_controller_stopped_in_real_time_trips_the_drive_and_is_named(runs, long_job, tmp_path):  # noqa: F811
    run = Run(long_job, tmp_path / "run", compose=[("servo", "plant")], realtime=True, rtf=0.5,
              stall_timeout_s=2.0, node_params={"servo": {"miss_budget": 5}})
    runs.append(run)
    pids = run.pids(400)
    os.kill(pids["axis"], signal.SIGSTOP)
    res = run.join(60.0)
    assert res.returncode == 1 and res.failed_node == "axis", res.message
    assert res.summary["failure"]["kind"] == "lagging" and "stopped" in res.message
    assert not [n for n, pid in pids.items() if _alive(pid)]
    # the time master ran on without the axis: its clock went on, and the servo's budget tripped it
    trips = [f for name, st in _statuses(res.bag) if name == "scara_servo" for f in faults_from_status(st)]
    assert trips and trips[0].kind == "deadline" and trips[0].unit == "servo"
    v = dict(trips[0].values)
    assert v["link"] == "servo.speed_command" and v["miss_budget"] == "5" and int(v["consecutive_misses"]) >= 5
    rt = res.summary["realtime"]
    assert rt["links"]["servo.speed_command"]["misses"] >= 5
    with Reader(res.bag) as r:     # the bag stays readable
        assert r.message_count > 0
