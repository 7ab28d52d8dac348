"""The compiled loop in real time, ROS-free (scara_engine.compiled_loop.run, ``rt``): the drive blocks
(servo + plant) with their commands from outside. In lockstep a missing command stops the loop
(WAIT); in real time it runs to the clock's tick, holds what is missing, and logs each sample's
first use as a hit or a miss (the events the hosts book, scara_ros.deadlines)."""

from __future__ import annotations

from pathlib import Path

from scara_common.params import load_robot
from scara_common.records import SpeedCommand
from scara_engine import compiled_loop as loop
from scara_engine.compiled import CompiledRunner
from scara_engine.graph import build_cores
from scara_main.controller import from_job_file

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "tests/data/ros_short.yaml"


def _drive(delays: dict[str, int] | None = None) -> CompiledRunner:
    params = load_robot()
    _, plan, _ = from_job_file(JOB, params)
    cores = build_cores(params, plan, delays=delays)
    return CompiledRunner(params, {"servo": cores.servo, "plant": cores.plant}, end_tick=400,
                          schedules={b: cores.schedules[b] for b in ("servo", "plant")})


def _events(cr: CompiledRunner) -> list[tuple[int, int, int, int]]:
    return [tuple(e) for e in cr.events.take().tolist()]


def test_in_lockstep_a_missing_command_waits_in_real_time_it_is_held_and_logged():
    cr = _drive()
    assert cr.run(200) == loop.WAIT and cr.tick == 0          # tick 0 needs the payload and speed command 0
    cr = _drive()
    cr.set_realtime()
    assert cr.run(200) == loop.UNTIL and cr.tick == 200        # never waits: the clock's tick is reached
    ev = _events(cr)
    cmd = [(t, s, h) for i, t, s, h in ev if i == loop.EV_CMD]
    pay = [(t, s, h) for i, t, s, h in ev if i == loop.EV_PAY]
    assert cmd == [(k, k, 0) for k in range(0, 200, 8)]         # each stamp once, at its first use, missed
    assert pay == [(k, k, 0) for k in (0, 80, 160)]
    assert not [e for e in ev if e[0] in (loop.EV_PWM, loop.EV_SETP)]   # produced here / not read here


def test_a_command_in_time_is_a_hit_and_a_delay_moves_its_first_use():
    cr = _drive({"servo.speed_command": 8})
    cr.set_realtime()
    for k in range(0, 120, 8):
        cr.rings.put_command(SpeedCommand(k, (0, 0, 0, 0), (0.0, 0.0, 0.0, 0.0), True))
    assert cr.run(100) == loop.UNTIL
    cmd = [(t, s, h) for i, t, s, h in _events(cr) if i == loop.EV_CMD]
    # the command of stamp s takes effect at s + 8: first used there, and it was in (hit)
    assert cmd == [(s + 8, s, 1) for s in range(0, 92, 8)]


def test_events_are_logged_in_lockstep_too_when_asked():
    cr = _drive()
    cr.log_events()
    for k in range(0, 40, 8):
        cr.rings.put_command(SpeedCommand(k, (0, 0, 0, 0), (0.0, 0.0, 0.0, 0.0), True))
    cr.rings.put_payload(0, 0.0, cr.constants(0.0))
    assert cr.run(41) == loop.WAIT and cr.tick == 40           # waits for the command of 40, logged nothing for it
    ev = _events(cr)
    assert [(t, s) for i, t, s, h in ev if i == loop.EV_CMD and h] == [(k, k) for k in range(0, 40, 8)]
    assert all(h == 1 for *_, h in ev)
