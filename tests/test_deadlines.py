"""Deadline accounting of real-time runs (scara_ros.deadlines), ROS-free: hits with their slack,
misses held and counted, late arrivals with their lateness, the time master's clock and overruns."""

from __future__ import annotations

import math

import pytest
from scara_ros.deadlines import SLACK_EDGES_US, DeadlineBook, LinkStats, WallClock, percentile


def test_a_sample_in_time_is_a_hit_with_its_slack():
    book = DeadlineBook(["servo.speed_command"])
    book.arrived("servo.speed_command", 8, t=1.0000)
    assert book.used("servo.speed_command", 8, True, t_exec=1.0003) == 0
    link = book.links["servo.speed_command"]
    assert (link.due, link.misses) == (1, 0)
    assert link.slack_s[0] == pytest.approx(300e-6)
    # 300 us falls in the bin [200, 400)
    assert link.hist[SLACK_EDGES_US.index(400)] == 1 and sum(link.hist) == 1


def test_misses_count_in_a_row_and_a_late_arrival_records_its_lateness():
    book = DeadlineBook(["plant.pwm"])
    assert book.used("plant.pwm", 10, False, t_exec=2.0) == 1
    assert book.used("plant.pwm", 11, False, t_exec=2.0002) == 2
    book.arrived("plant.pwm", 10, t=2.0005)          # came 500 us after the tick that needed it
    link = book.links["plant.pwm"]
    assert link.late_arrivals == 1 and link.worst_lateness_s == pytest.approx(500e-6)
    book.arrived("plant.pwm", 12, t=2.0003)
    assert book.used("plant.pwm", 12, True, t_exec=2.0004) == 0   # a hit ends the run of misses
    s = link.summary()
    assert (s["due"], s["misses"], s["max_consecutive_misses"]) == (3, 2, 2)
    assert s["miss_ratio"] == pytest.approx(2 / 3)
    assert s["worst_lateness_us"] == pytest.approx(500.0)
    st = book.status()
    assert st["rt.plant.pwm.misses"] == "2" and st["rt.plant.pwm.worst_lateness_us"] == "500"


def test_samples_nobody_uses_any_more_are_forgotten():
    book = DeadlineBook(["servo.speed_command"])
    for stamp in (0, 8, 16):
        book.arrived("servo.speed_command", stamp, t=0.0)
    book.used("servo.speed_command", 16, True, t_exec=0.001)
    assert book._arrived["servo.speed_command"] == {}


def test_percentiles_are_nearest_rank_and_empty_is_nan():
    assert math.isnan(percentile([], 0.5))
    assert percentile([1.0, 2.0, 3.0, 4.0, 5.0], 0.5) == 3.0
    assert percentile([1.0, 2.0], 0.99) == 2.0
    s = LinkStats("x").summary()
    assert s["slack_us"]["p50"] is None and s["miss_ratio"] == 0.0


def test_the_clock_says_which_ticks_are_due_and_counts_overruns():
    clock = WallClock(t0=100.0, tick_s=0.2e-3, rtf=0.5)     # one tick per 0.4 ms
    assert clock.period_s == pytest.approx(0.4e-3)
    assert clock.until(99.0) == 0 and clock.until(100.0) == 1 and clock.until(100.0 + 1.01e-3) == 3
    clock.ran(0, 3, now=100.0 + 0.85e-3)    # tick 0 due at 100.0 ran 0.85 ms late: > one period
    assert clock.overruns == 2               # ticks 0 and 1 (tick 2 was only 0.05 ms late)
    assert clock.worst_overrun_s == pytest.approx(0.45e-3)
    clock.ran(3, 4, now=clock.due(3) + 0.1e-3)
    assert clock.overruns == 2
    clock.ran(4, 2504, now=clock.due(2503))
    # simulated from the first tick run to the last over the wall between their runs
    assert clock.rtf_achieved == pytest.approx(2503 * 0.2e-3 / (clock.due(2503) - 100.00085), rel=1e-9)
    assert clock.summary()["rtf_requested"] == 0.5
    with pytest.raises(ValueError, match="rtf"):
        WallClock(0.0, 0.2e-3, 0.0)


def test_a_grained_clock_runs_groups_ending_on_multiples_when_their_last_tick_is_due():
    clock = WallClock(t0=100.0, tick_s=0.2e-3, rtf=1.0, grain=8)
    p = clock.period_s
    assert [clock.group_end(k) for k in (0, 1, 7, 8, 9, 16)] == [0, 8, 8, 8, 16, 16]
    assert clock.wake(1) == clock.wake(8) == clock.due(8) and clock.wake(9) == clock.due(16)
    # ticks 1..8 may run only once tick 8 is due; then 9..16 wait for tick 16
    assert clock.until(100.0 + 7.9 * p) == 1 and clock.until(clock.due(8) + 1e-9) == 9
    assert clock.until(clock.due(15) + 1e-9) == 9 and clock.until(clock.due(16) + 1e-9) == 17
    clock.ran(1, 9, clock.due(8) + 0.5 * p)       # the group on time (its first tick 7.5 periods "late")
    assert clock.overruns == 0
    clock.ran(9, 17, clock.due(16) + 1.5 * p)     # the group more than one period after it was due
    assert clock.overruns == 8 and clock.worst_overrun_s == pytest.approx(0.5 * p)
    # one tick per group is the clock of every tick
    one = WallClock(t0=100.0, tick_s=0.2e-3, rtf=1.0)
    assert [one.until(one.due(k) + 1e-9) for k in range(5)] == [1, 2, 3, 4, 5] and one.wake(3) == one.due(3)
    with pytest.raises(ValueError, match="grain"):
        WallClock(0.0, 0.2e-3, 1.0, grain=0)
