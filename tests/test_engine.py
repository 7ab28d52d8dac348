"""In-process engine: multirate schedule in the bag, determinism, averaged vs switched PWM."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.cli import default_job
from scara_common import msgfields as wire
from scara_common import records as c
from scara_common.params import load_robot
from scara_common.timebase import TICK_NS
from scara_design.summary import summarize_run
from scara_engine.inprocess import run_inprocess
from scara_record import bag
from scara_record import cdr as messages

FIG8 = default_job()
SHORT_END = 1000  # 0.2 s: ticks 0..1000

# period (ticks) of each topic in the architecture's schedule
PERIODS = {
    c.TOPIC_SENSORS: 1,
    c.TOPIC_PWM: 1,
    c.TOPIC_SPEED_COMMAND: 8,
    c.TOPIC_SETPOINT: 80,
    c.TOPIC_PAYLOAD: 80,
    c.TOPIC_DESIRED: 80,
    c.TOPIC_JOINT_STATES: 5,
    c.TOPIC_MOTOR_STATES: 5,
    c.TOPIC_CLOCK: 5,
    c.TOPIC_CURRENT_COMMAND: 5,
}


def _raw(path):
    """topic -> [(log_ns, bytes)] in bag order."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(path) as r:
        for conn, t, data in r.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    return out


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("engine")
    a = run_inprocess(FIG8, out_dir=base / "a", progress=False, end_tick=SHORT_END)
    b = run_inprocess(FIG8, out_dir=base / "b", progress=False, end_tick=SHORT_END)
    summarize_run(a)
    summarize_run(b)
    return a, b


def test_schedule_counts_and_stamps(short_runs):
    run, _ = short_runs
    raw = _raw(run.bag)
    for topic, p in PERIODS.items():
        stamps = [t for t, _ in raw[topic]]
        assert stamps == [k * TICK_NS for k in range(0, SHORT_END + 1, p)], topic
    # diagnostics: servo and plant every 500 ticks; axis at multiples of 1000; main at multiples of 2000
    diag = [(t // TICK_NS, s.name) for t, m in bag.read_bag(run.bag, [c.TOPIC_DIAGNOSTICS])[c.TOPIC_DIAGNOSTICS]
            for s in m.status]
    expect = [(0, wire.NODE_MAIN), (0, wire.NODE_AXIS), (0, wire.NODE_SERVO), (0, wire.NODE_PLANT),
              (500, wire.NODE_SERVO), (500, wire.NODE_PLANT),
              (1000, wire.NODE_AXIS), (1000, wire.NODE_SERVO), (1000, wire.NODE_PLANT)]
    assert diag == expect
    assert [t for t, _ in raw[c.TOPIC_ROBOT_DESCRIPTION]] == [0]
    assert run.summary["end_tick"] == SHORT_END and run.summary["interrupted"] is False


def test_messages_decode_with_wire(short_runs):
    """Every control-path message decodes with the wire decoders (integrality, tick grid)."""
    run, _ = short_runs
    got = bag.read_bag(run.bag, [c.TOPIC_SENSORS, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT,
                                 c.TOPIC_CLOCK])
    ticks = [wire.decode_sensors(m).tick for _, m in got[c.TOPIC_SENSORS]]
    assert ticks == list(range(SHORT_END + 1))
    for _, m in got[c.TOPIC_PWM]:
        s = wire.decode_pwm(messages.from_rosbags(m))
        assert 1 <= len(s.starts_ns) <= 17
    sp = [wire.decode_setpoint(messages.from_rosbags(m)) for _, m in got[c.TOPIC_SETPOINT]]
    # the A setpoints of Fig. 8 increase monotonically (0 -> 100 deg), the others stay put
    a = [s.counts[0] for s in sp]
    assert all(x <= y for x, y in zip(a, a[1:], strict=False)) and a[-1] > a[0]
    assert [wire.decode_clock(messages.from_rosbags(m)) for _, m in got[c.TOPIC_CLOCK]] == list(
        range(0, SHORT_END + 1, 5))


def test_two_runs_give_identical_bags(short_runs):
    a, b = short_runs
    ra, rb = _raw(a.bag), _raw(b.bag)
    assert ra.keys() == rb.keys()
    for topic in ra:
        assert len(ra[topic]) == len(rb[topic]), topic
        for (ta, da), (tb, db) in zip(ra[topic], rb[topic], strict=True):
            assert ta == tb and da == db, topic


def test_summary_json_written(short_runs):
    run, _ = short_runs
    s = json.loads((run.run_dir / "summary.json").read_text())
    assert s["engine"] == "inprocess" and s["pwm_mode"] == "switched"
    assert set(s["peak_motor_torque_nm"]) == {"A", "B", "Z", "W"}
    assert s["message_counts"][c.TOPIC_SENSORS] == SHORT_END + 1
    assert s["bag"].endswith("bag") and (run.run_dir / "robot.yaml").is_file()


@pytest.fixture(scope="module")
def modes(tmp_path_factory):
    base = tmp_path_factory.mktemp("modes")
    runs = {m: run_inprocess(FIG8, out_dir=base / m, mode=m, progress=False) for m in ("switched", "averaged")}
    for r in runs.values():
        summarize_run(r)
    return runs


def test_averaged_vs_switched(modes):
    """The averaged plant drops the current ripple, nothing else.

    Measured (fig8): final A position differs by ~0.001 deg, final TCP by ~0.014 mm, A peak
    motor torque by ~5 %, RMS by < 1 %. Bounds: the final positions of both must agree to the
    robot's repeatability (0.02 mm, Table 1) plus one A-encoder count at the tool
    (a1 + a2) * 2 pi / (4000 * 100) ~ 0.01 mm; the peak torque can differ by at most the
    ripple amplitude K_t * DCV * Tc / (8 L) (centred PWM, worst duty 0.5) and the RMS,
    which averages the ripple out, by less than 5 %.
    """
    params = load_robot()
    sw, av = modes["switched"], modes["averaged"]
    _, q_sw, _, _ = bag.joint_state_arrays(sw.bag, c.TOPIC_JOINT_STATES)
    _, q_av, _, _ = bag.joint_state_arrays(av.bag, c.TOPIC_JOINT_STATES)
    m = params.motors[0]
    a_total = params.a1_m + params.a2_m
    count_at_tool = a_total * 2 * math.pi / (m.counts_per_rev * m.gear_ratio)
    dq_tool = abs(q_sw[-1, 0] - q_av[-1, 0]) * a_total
    assert dq_tool < params.repeatability_m + count_at_tool
    ripple = m.kt_Nm_per_A * params.drive.bus_voltage_V * params.drive.pwm_carrier_period_ns * 1e-9 / (
        8 * m.inductance_H)
    d_peak = abs(sw.summary["peak_motor_torque_nm"]["A"] - av.summary["peak_motor_torque_nm"]["A"])
    assert d_peak < ripple
    rms_sw, rms_av = sw.summary["rms_motor_torque_nm"]["A"], av.summary["rms_motor_torque_nm"]["A"]
    assert abs(rms_sw - rms_av) < 0.05 * rms_sw
    assert np.array_equal(q_sw.shape, q_av.shape)
    print(f"\naveraged vs switched: dq_A_final = {math.degrees(abs(q_sw[-1, 0] - q_av[-1, 0])):.2e} deg, "
          f"dTCP_final = {abs(sw.summary['final_tcp_error_mm'] - av.summary['final_tcp_error_mm']):.3f} mm, "
          f"peak A {sw.summary['peak_motor_torque_nm']['A']:.4f} vs {av.summary['peak_motor_torque_nm']['A']:.4f} "
          f"N m (bound {ripple:.3f}), wall {sw.wall_time_s:.2f} s vs {av.wall_time_s:.2f} s")


def test_protection_trip_reaches_the_summary_from_the_bag(tmp_path):
    """A tiny A/B following-error limit: the cores' own fault lists (main, axis, servo, plant, by tick)
    come back from the bag's last /diagnostics statuses; the trip tick has its extra diagnostics."""
    import re

    from scara_common.params import DEFAULT_PATH
    from scara_design.summary import summarize
    from scara_engine.inprocess import build_cores, run_cores
    from scara_main.controller import from_job_file

    robot = tmp_path / "robot.yaml"
    key = "following_error_limit_counts: "
    robot.write_text(re.sub(key + r"\[\s*\d+,\s*\d+,", key + "[300, 300,", DEFAULT_PATH.read_text(), count=1))
    params = load_robot(robot)
    job = tmp_path / "job.yaml"
    job.write_text("job: t\nrobot: null\npoints:\n  p0: {joints: [0, 0, 0, 0]}\n  p1: {joints: [5, -4, 2, 10]}\n"
                   "start: p0\nmotions:\n  - {type: ptp, to: p1, speed: 50, accel: 100}\nsettle: 0.05\n")
    _, plan, _ = from_job_file(job, params)
    cores = build_cores(params, plan)
    run = tmp_path / "run"
    run.mkdir()
    with bag.BagWriter(run / "bag") as w:
        run_cores(cores, w.write, end_tick=600)
    s = summarize(run, "inprocess", job, 1.0, params=params)
    mine = sorted([f for u in (cores.main, cores.axis, cores.servo, cores.plant) for f in u.faults],
                  key=lambda f: f.tick)
    assert mine and s["tripped"] and s["faults"] == [f.to_dict() for f in mine]
    assert cores.servo.disabled_by is not None and cores.servo.disabled_by.tick == mine[0].tick
    diag_ticks = [t // TICK_NS for t, _ in _raw(run / "bag")[c.TOPIC_DIAGNOSTICS]]
    assert sorted(diag_ticks) == sorted([0, 0, 0, 0, 500, 500, mine[0].tick, mine[0].tick])   # axis + servo
