"""MainController (scara_main.controller): 16 ms setpoints, end tick, tick grid, status."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scara_common.params import load_robot
from scara_main.controller import MainController, from_job_file
from scara_main.job import load_job
from scara_main.planner import Plan

JOBS = Path(__file__).resolve().parents[1] / "ros2_ws/src/scara_main/scara_main/jobs"


def _round_half_away(x: float) -> int:
    return int(math.floor(x + 0.5)) if x >= 0 else -int(math.floor(-x + 0.5))


def _fig8_angle_deg(t: float) -> float:
    """A-axis angle of fig8.yaml from the documented profile, by hand.

    V = 180 deg/s, A = 750 deg/s^2 -> T = 0.91556 s, rounded up to 4578 ticks = 0.9156 s; the
    stretched profile keeps A: V' = (T - sqrt(T^2 - 6 D / A)) A / 3, Ta = 1.5 V'/A, Tc = T - 2 Ta.
    """
    D, A, T = 100.0, 750.0, 4578 * 0.2e-3
    v = (T - math.sqrt(T * T - 6 * D / A)) * A / 3
    ta = 1.5 * v / A
    tc = T - 2 * ta
    v = D / (ta + tc)
    if t <= 0:
        return 0.0
    if t >= T:
        return D
    if t < ta:
        s = t / ta
        return v * ta * (s**3 - s**4 / 2)
    if t < ta + tc:
        return v * ta / 2 + v * (t - ta)
    r = (T - t) / ta
    return D - v * ta * (r**3 - r**4 / 2)


@pytest.fixture(scope="module")
def fig8():
    return from_job_file(JOBS / "fig8.yaml")


def test_setpoint_counts_hand_computed(fig8):
    params, plan, ctl = fig8
    counts_per_deg = 100 * 4000 / 360.0      # harmonic drive 1:100, 1000 lines x4 per motor rev
    for n in list(range(0, 62)) + [75, 76, 200]:
        tick = 80 * n
        sp = ctl.step(tick)
        t_next = (tick + 80) * 0.2e-3
        expected_a = _round_half_away(_fig8_angle_deg(t_next) * counts_per_deg)
        assert sp.tick == tick
        assert sp.counts == (expected_a, 0, 0, 0), n
        assert sp.q_des[0] == pytest.approx(math.radians(_fig8_angle_deg(tick * 0.2e-3)), abs=1e-9)
        assert sp.payload_kg == 0.0
    assert ctl.step(80 * 200).counts == (111111, 0, 0, 0)   # 100 deg = 111111.1 counts


def test_counts_follow_plan_all_axes():
    params, plan, ctl = from_job_file(JOBS / "lin_circ.yaml")
    n = params.motor_array("gear_ratio")
    cpr = params.motor_array("counts_per_rev")
    assert ctl.initial_counts == (0, _round_half_away(math.radians(90) * 80 * 4000 / (2 * math.pi)), 0, 0)
    for tick in range(0, ctl.end_tick + 1, 80 * 7):
        q, _, _ = plan.sample((tick + 80) * 200_000 * 1e-9)
        expected = tuple(_round_half_away(v) for v in q * n * cpr / (2 * math.pi))
        sp = ctl.step(tick)
        assert sp.counts == expected
        q_now, qd_now, _ = plan.sample(tick * 200_000 * 1e-9)
        assert np.array_equal(sp.q_des, q_now) and np.array_equal(sp.qd_des, qd_now)


def test_end_tick(fig8):
    _, plan, ctl = fig8
    # motion 4578 ticks (see _fig8_angle_deg) + settle 0.3 s = 1500 ticks = 6078 -> next multiple of 80: 6080
    assert plan.duration_ticks == 4578 and plan.settle_ticks == 1500
    assert ctl.end_tick == 6080
    params = load_robot()
    fig7 = Plan(params, load_job(JOBS / "fig7.yaml", params))
    c7 = MainController(params, fig7)
    assert c7.end_tick % 80 == 0
    assert c7.end_tick - 80 < fig7.duration_ticks + fig7.settle_ticks <= c7.end_tick
    assert c7.step(0).payload_kg == 4.0


@pytest.mark.parametrize("tick", [40, 81, -80, 1.5, True])
def test_off_grid_tick_raises(fig8, tick):
    with pytest.raises(ValueError):
        fig8[2].step(tick)


def test_status_and_determinism(fig8):
    params, plan, _ = fig8
    a, b = MainController(params, plan), MainController(params, plan)
    assert a.status()["mode"] == "playback" and a.status()["phase"] == "idle"
    for tick in range(0, a.end_tick + 160, 80):
        assert a.step(tick) == b.step(tick)
        assert a.status() == b.status()
    a.step(0)
    st = a.status()
    assert (st["motion"], st["motion_type"], st["phase"], st["job"]) == ("0", "ptp", "move", "fig8")
    a.step(4640)
    assert a.status()["phase"] == "settle" and a.status()["motion"] == "-"
    a.step(a.end_tick)
    assert a.status()["phase"] == "done"
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in a.status().items())
