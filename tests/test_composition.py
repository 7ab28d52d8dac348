"""The runner of composed blocks (scara_common.composition) without ROS: lockstep waiting rule, hold
grid, order, bounds, hand-over between co-located blocks, update order."""

from __future__ import annotations

import random

import pytest
from scara_common.composition import TOPIC_DIAGNOSTICS, LockstepError, Runner
from scara_common.graph import GRAPH, ORDER
from scara_common.schedule import Input, Output, Schedule, update_order


class Recorder:
    """A feedthrough block that records the inputs of each of its steps and publishes its tick."""

    def __init__(self, schedule: Schedule) -> None:
        self.SCHEDULE = schedule
        self.seen: dict[int, dict] = {}
        self.faults: list = []
        self.disabled_by = None

    def io(self, tick, inputs):
        self.seen[tick] = dict(inputs)
        return [(o.topic, tick) for o in self.SCHEDULE.outputs if o.due(tick)]

    def status(self):
        return {"tick": str(max(self.seen, default=-1))}


def servo_like() -> Recorder:
    return Recorder(Schedule("servo", "n_servo", 1, (Input("sensors", "/s"), Input("speed", "/c", hold=8, when=(5,))),
                             (Output("/p", 1),), "/p", diagnostics=False))


def run(block, **kw):
    out = []
    return Runner([block], lambda t, k, v: out.append((t, k)), **kw), out


def test_the_servo_waits_for_sensors_and_the_held_speed_command():
    b = servo_like()
    r, out = run(b)
    r.offer("/s", 0, "s0")
    assert r.pump() == 0 and r.missing() == [("/c", 0)]
    r.offer("/c", 0, "c0")
    assert r.pump() == 1 and b.seen[0] == {"sensors": "s0", "speed": "c0"}
    for k in range(1, 5):          # ticks 1..4 need only their sensors
        r.offer("/s", k, f"s{k}")
    assert r.pump() == 4 and [b.seen[k] for k in range(1, 5)] == [{"sensors": f"s{k}"} for k in range(1, 5)]
    r.offer("/s", 5, "s5")         # tick 5 uses the command of tick 8 floor(5/8) = 0
    assert r.pump() == 1 and b.seen[5] == {"sensors": "s5", "speed": "c0"}
    for k in range(6, 11):
        r.offer("/s", k, f"s{k}")
    assert r.pump() == 4 and r.tick == 10 and r.missing() == [("/c", 8)]   # tick 10 needs command 8
    r.offer("/c", 8, "c8")
    assert r.pump() == 1 and b.seen[10] == {"sensors": "s10", "speed": "c8"}
    assert out == [("/p", k) for k in range(11)]


def test_arrival_order_does_not_change_the_computation():
    # independent formulation: what each tick must see, built from the hold rule by hand
    expected = {k: {"sensors": k, **({"speed": 8 * (k // 8)} if k % 5 == 0 else {})} for k in range(200)}
    msgs = [("/s", k) for k in range(200)] + [("/c", k) for k in range(0, 200, 8)]
    for seed in range(5):
        random.Random(seed).shuffle(msgs)
        b = servo_like()
        r, _ = run(b, last=199)
        for topic, k in msgs:
            r.offer(topic, k, k)
            r.pump()
        assert b.seen == expected and r.done


def test_the_inbox_stays_bounded_and_ignores_what_no_tick_uses():
    b = Recorder(Schedule("axis", "n_axis", 8, (Input("sensors", "/s", hold=8, when=(8,)),
                                                 Input("setpoint", "/sp", hold=80, when=(8,))),
                          (Output("/c", 8),), "/c", diagnostics=False))
    r, _ = run(b)
    for k in range(0, 800):
        assert r.offer("/s", k, k) == (k % 8 == 0)        # the axis uses every 8th sample
        if k % 80 == 0:
            r.offer("/sp", k, k)
        r.pump()
        assert sum(len(v) for v in r._box.values()) <= 3
    assert r.tick == 800 and b.seen[792] == {"sensors": 792, "setpoint": 720}


def test_violations_and_late_samples():
    b = servo_like()
    r, _ = run(b)
    r.offer("/s", 0, 0)
    with pytest.raises(LockstepError, match="duplicate"):
        r.offer("/s", 0, 0)
    assert r.offer("/c", 3, 0) is False        # off the hold grid of every reader: ignored
    assert r.offer("/unknown", 0, 0) is False
    r.offer("/c", 0, 0)
    r.pump()
    assert r.offer("/s", 0, 0) is False and r.late == {"/s": 1}   # for a tick already run: counted


def test_the_last_tick_ends_the_run_without_the_plant_update():
    class Plantish(Recorder):
        def __init__(self):
            super().__init__(Schedule("plant", "n_plant", 1, (Input("pwm", "/p"), Input("payload", "/m", hold=80,
                                      when=(80,))), (Output("/s", 1),), "/s", feedthrough=False, diagnostics=False))
            self.updated = []

        def publish(self, tick):
            return [("/s", tick)]

        def take(self, tick, inputs):
            self.seen[tick] = dict(inputs)

        def update(self, tick):
            self.updated.append(tick)

    b = Plantish()
    r, out = run(b, last=99)
    r.offer("/m", 0, 1.0)
    r.offer("/m", 80, 2.0)
    for k in range(120):
        if k <= 99:
            r.offer("/p", k, k)
        r.pump()
    assert r.done and sorted(b.seen) == list(range(100)) and b.updated == list(range(99))
    assert b.seen[0]["payload"] == 1.0 and b.seen[80]["payload"] == 2.0 and "payload" not in b.seen[1]
    assert out == [("/s", k) for k in range(100)]      # the outputs of the last tick are published
    assert r.offer("/p", 100, 0) is False              # beyond the run: ignored


def test_co_located_blocks_hand_over_and_diagnostics_follow_each_step():
    src = Recorder(Schedule("main", "n_main", 4, (), (Output("/a", 4),), "/a"))
    dst = Recorder(Schedule("axis", "n_axis", 2, (Input("a", "/a", hold=4, when=(2,)),), (Output("/b", 2),), "/b"))
    out = []
    r = Runner([dst, src], lambda t, k, v: out.append((t, k)), last=8)
    assert r.external == {}           # nothing from outside: it runs by itself
    r.pump()
    assert r.done and dst.seen[6] == {"a": 4} and dst.seen[8] == {"a": 8}
    # in a tick: the producer first (update order), each block's /diagnostics right after its step
    assert out[:4] == [("/a", 0), (TOPIC_DIAGNOSTICS, 0), ("/b", 0), (TOPIC_DIAGNOSTICS, 0)]


def test_the_graph_update_order_and_loops():
    assert [(p.block, p.kind) for p in ORDER] == [("plant", "output"), ("main", "step"), ("axis", "step"),
                                                   ("servo", "step"), ("plant", "update")]
    assert update_order(tuple(reversed(GRAPH))) == ORDER      # the data, not the declaration order
    a = Schedule("a", "na", 1, (Input("x", "/y"),), (Output("/x", 1),), "/x")
    b = Schedule("b", "nb", 1, (Input("y", "/x"),), (Output("/y", 1),), "/y")
    with pytest.raises(ValueError, match="algebraic loop"):
        update_order((a, b))
    delayed = Schedule("b", "nb", 1, (Input("y", "/x", delay=1),), (Output("/y", 1),), "/y")
    assert [p.block for p in update_order((a, delayed))] == ["b", "a"]


def test_bad_declarations():
    with pytest.raises(ValueError):
        Schedule("a", "n", 8, (Input("x", "/x"), Input("x", "/y")), (Output("/o", 8),), "/o")
    with pytest.raises(ValueError, match="grid"):
        Schedule("a", "n", 8, (), (Output("/o", 4),), "/o")
    with pytest.raises(ValueError):
        Input("a", "/a", hold=0)


def test_link_delays_are_checked():
    from scara_common.graph import MAX_LINK_DELAY, link_delays, with_link_delays

    assert link_delays({"plant.pwm": 2, "servo.speed_command": 0}) == {"plant.pwm": 2}
    assert with_link_delays({"plant.pwm": 2})["plant"].input("pwm").delay == 2
    for bad, why in [({"axis.setpoint": 1}, "not a delayable input"), ({"plant.pwm": -1}, "0..80"),
                     ({"plant.pwm": MAX_LINK_DELAY + 1}, "0..80"), ({"plant.pwm": 1.5}, "integer"),
                     ({"plant.pwm": True}, "integer")]:
        with pytest.raises(ValueError, match=why):
            link_delays(bad)
