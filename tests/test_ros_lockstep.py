"""Lockstep inbox (scara_ros.lockstep) without ROS: waiting rule, hold grid, order, bounds."""

from __future__ import annotations

import random

import pytest
from scara_ros.lockstep import Input, Lockstep, LockstepError


def servo_lock() -> Lockstep:
    return Lockstep([Input("sensors"), Input("speed", hold=8, when=5)])


def test_servo_waits_for_sensors_and_the_held_speed_command():
    lock, ran = servo_lock(), []
    step = lambda k, inp: ran.append((k, dict(inp)))  # noqa: E731
    lock.offer("sensors", 0, "s0")
    assert lock.pump(step) == 0 and lock.missing() == [("speed", 0)]
    lock.offer("speed", 0, "c0")
    assert lock.pump(step) == 1 and ran[-1] == (0, {"sensors": "s0", "speed": "c0"})
    for k in range(1, 5):          # ticks 1..4 need only their sensors
        lock.offer("sensors", k, f"s{k}")
    assert lock.pump(step) == 4 and [r[1] for r in ran[1:]] == [{"sensors": f"s{k}"} for k in range(1, 5)]
    lock.offer("sensors", 5, "s5")  # tick 5 uses the command of tick 8*floor(5/8) = 0
    assert lock.pump(step) == 1 and ran[-1] == (5, {"sensors": "s5", "speed": "c0"})
    for k in range(6, 11):
        lock.offer("sensors", k, f"s{k}")
    assert lock.pump(step) == 4 and lock.next_tick == 10   # tick 10 needs the command of tick 8
    assert lock.missing() == [("speed", 8)]
    lock.offer("speed", 8, "c8")
    assert lock.pump(step) == 1 and ran[-1] == (10, {"sensors": "s10", "speed": "c8"})


def test_tick_40_needs_the_command_of_the_same_tick():
    # 40 is a multiple of both 5 and 8: the servo waits for the axis output of tick 40
    lock = servo_lock()
    for k in range(41):
        lock.offer("sensors", k, k)
        if k % 8 == 0 and k < 40:
            lock.offer("speed", k, k)
    lock.pump(lambda t, inp: None)
    assert lock.next_tick == 40 and lock.missing() == [("speed", 40)]


def test_arrival_order_does_not_change_the_computation():
    # independent formulation: what each tick must see, built from the hold rule by hand
    expected = {k: {"sensors": k, **({"speed": 8 * (k // 8)} if k % 5 == 0 else {})} for k in range(200)}
    msgs = [("sensors", k) for k in range(200)] + [("speed", k) for k in range(0, 200, 8)]
    for seed in range(5):
        random.Random(seed).shuffle(msgs)
        lock, seen = servo_lock(), {}

        def record(t, inp, seen=seen):
            seen[t] = dict(inp)

        for key, k in msgs:
            lock.offer(key, k, k)
            lock.pump(record)
        assert seen == expected


def test_inbox_stays_bounded_and_drops_what_no_tick_uses():
    lock = Lockstep([Input("sensors"), Input("setpoint", hold=80)], period=8)
    for k in range(0, 800):
        used = lock.offer("sensors", k, k)
        assert used == (k % 8 == 0)        # axis uses every 8th sample
        if k % 80 == 0:
            lock.offer("setpoint", k, k)
        lock.pump(lambda t, inp: None)
        assert sum(len(v) for v in lock.pending().values()) <= 2
    assert lock.next_tick == 800


def test_violations_are_refused():
    lock = servo_lock()
    lock.offer("sensors", 0, 0)
    with pytest.raises(LockstepError, match="duplicate"):
        lock.offer("sensors", 0, 0)
    with pytest.raises(LockstepError, match="grid"):
        lock.offer("speed", 3, 0)
    with pytest.raises(LockstepError, match="unknown"):
        lock.offer("pwm", 0, 0)
    lock.offer("speed", 0, 0)
    lock.pump(lambda t, inp: None)
    with pytest.raises(LockstepError, match="after the ticks"):
        lock.offer("sensors", 0, 0)


def test_last_tick_ends_the_schedule():
    lock = Lockstep([Input("pwm"), Input("payload", hold=80, when=80)], last=99)
    lock.offer("payload", 0, 1.0)
    lock.offer("payload", 80, 2.0)
    got = {}
    for k in range(120):
        lock.offer("pwm", k, k) if k <= 99 else None
        lock.pump(lambda t, inp: got.__setitem__(t, inp.get("payload")))
    assert lock.done and sorted(got) == list(range(100))
    assert got[0] == 1.0 and got[80] == 2.0 and got[1] is None
    assert lock.offer("pwm", 100, 0) is False          # beyond the schedule: ignored


def test_bad_construction():
    with pytest.raises(ValueError):
        Lockstep([Input("a"), Input("a")])
    with pytest.raises(ValueError):
        Lockstep([Input("a")], period=8, first=4)
    with pytest.raises(ValueError):
        Input("a", hold=0)
