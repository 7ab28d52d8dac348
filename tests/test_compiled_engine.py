"""Compiled engine (scara_engine.compiled): the step-by-step engine's bag byte for byte, on the blocks' own kernels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from scara_common import msgfields as mf
from scara_common.params import DEFAULT_PATH, load_robot
from scara_common.schedule import Phase, update_order
from scara_design.summary import summarize_run
from scara_engine import compiled_loop
from scara_engine.compiled import run_compiled
from scara_engine.graph import GRAPH
from scara_engine.inprocess import run_inprocess
from scara_record import bag, cdr
from scara_record.blockwriter import REC_HEADER, ROW_FLOATS, _pwm_msg, templates
from scara_servo.pwm import PwmGenerator

ROOT = Path(__file__).resolve().parents[1]
JOBS = ROOT / "ros2_ws/src/scara_main/scara_main/jobs"
FIG8 = JOBS / "fig8.yaml"
SHORT = ROOT / "tests/data/ros_short.yaml"


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, CDR bytes) of every message in the reader's order."""
    with Reader(path) as r:
        return [(c.topic, t, bytes(d)) for c, t, d in r.messages()]


def _same_run(tmp_path: Path, job, mode: str, **kw) -> object:
    ref = run_inprocess(job, out_dir=tmp_path / "ref", mode=mode, progress=False, **kw)
    fast = run_compiled(job, out_dir=tmp_path / "fast", mode=mode, progress=False, **kw)
    a, b = _messages(ref.bag), _messages(fast.bag)
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x == y, f"message {i}: {x[0]} @ {x[1]} differs from {y[0]} @ {y[1]}"
    assert bag.topic_counts(ref.bag) == bag.topic_counts(fast.bag)
    drop = {"wall_time_s", "real_time_factor", "bag"}
    assert {k: v for k, v in summarize_run(ref).items() if k not in drop} == {
        k: v for k, v in summarize_run(fast).items() if k not in drop}
    assert fast.last_tick == ref.last_tick and fast.interrupted == ref.interrupted
    return fast


@pytest.mark.parametrize("mode", ["switched", "averaged"])
def test_fig8_bag_identical_to_the_step_by_step_engine(tmp_path, mode):
    _same_run(tmp_path, FIG8, mode)


def test_short_job_identical_and_block_boundaries(tmp_path, monkeypatch):
    # blocks of 2000 ticks: the loop state (marks, held measurement and setpoint) crosses block boundaries
    import scara_engine.compiled as ce

    monkeypatch.setattr(ce, "BLOCK_TICKS", 2000)
    _same_run(tmp_path / "short", SHORT, "switched")
    _same_run(tmp_path / "part", FIG8, "switched", end_tick=4321)


def test_trips_run_compiled_and_identical(tmp_path):
    """A following-error trip (axis), the servo disabled by the drive enable, all in the kernels."""
    text = DEFAULT_PATH.read_text()
    assert "following_error_limit_counts: [5600, 5600, 3200, 900]" in text
    robot = tmp_path / "tight.yaml"
    robot.write_text(text.replace("following_error_limit_counts: [5600, 5600, 3200, 900]",
                                  "following_error_limit_counts: [3, 3, 3, 3]"))
    fast = _same_run(tmp_path, SHORT, "switched", params=load_robot(robot), robot_file=robot)
    faults = summarize_run(fast)["faults"]
    assert faults and faults[0]["unit"] == "axis" and faults[0]["kind"] == "following_error"


def test_a_topic_subset_records_those_messages_of_the_full_bag(tmp_path):
    """``topics``: the observation topics only (a sweep's bag); every message recorded is the full
    bag's, in its order; the 5 kHz topics are computed and not written."""
    keep = {mf.TOPIC_JOINT_STATES, mf.TOPIC_SETPOINT, mf.TOPIC_CLOCK}
    full = run_compiled(SHORT, out_dir=tmp_path / "full", progress=False)
    part = run_compiled(SHORT, out_dir=tmp_path / "part", progress=False, topics=keep)
    want = keep | {mf.TOPIC_DIAGNOSTICS, mf.TOPIC_ROBOT_DESCRIPTION}
    got = _messages(part.bag)
    assert {t for t, _, _ in got} == want
    assert got == [m for m in _messages(full.bag) if m[0] in want]
    with pytest.raises(ValueError, match="not contract topics"):
        run_compiled(SHORT, out_dir=tmp_path / "bad", progress=False, topics={"/scara/nope"})


@pytest.mark.parametrize("delays", [{"plant.pwm": 2}, {"servo.speed_command": 3, "plant.pwm": 1}],
                         ids=["pwm2", "cmd3+pwm1"])
def test_link_delays_identical_in_both_engines(tmp_path, delays):
    """Both engines implement the same link delays: the bags are equal, and differ from the undelayed run."""
    fast = _same_run(tmp_path, SHORT, "switched", delays=delays)
    plain = run_compiled(SHORT, out_dir=tmp_path / "plain", progress=False)
    assert _messages(plain.bag) != _messages(fast.bag)
    meta = yaml.safe_load((fast.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["link_delay_ticks"] == ",".join(f"{k}={v}" for k, v in sorted(delays.items()))


def test_a_delayed_command_takes_effect_d_ticks_later(monkeypatch):
    """The plant at tick k applies the PWM the servo computed at k - d (bridges off before the first),
    the servo at k uses the speed command of the axis sample in force at k - d."""
    from scara_engine.inprocess import build_cores, run_cores
    from scara_main.controller import from_job_file

    prm, plan, _ = from_job_file(SHORT, None)
    cores = build_cores(prm, plan, delays={"plant.pwm": 3, "servo.speed_command": 5})
    took, used = [], []
    take, step = cores.plant.take, cores.servo.step
    monkeypatch.setattr(cores.plant, "take", lambda k, ins: (took.append((k, ins.get("pwm"))), take(k, ins))[1])
    monkeypatch.setattr(cores.servo, "step", lambda k, s, c: (used.append((k, c)), step(k, s, c))[1])
    run_cores(cores, lambda m: None, end_tick=40)
    assert [(k, p) for k, p in took[:3]] == [(0, None), (1, None), (2, None)]
    assert all(p.tick == k - 3 for k, p in took[3:])
    cmds = {k: c for k, c in used if c is not None}
    assert min(cmds) == 5 and all(c.tick == (k - 5) - (k - 5) % 8 for k, c in cmds.items())


def test_the_loop_follows_the_schedule(monkeypatch):
    """The loop's fixed structure is checked against the update order the schedule derives."""
    assert compiled_loop.check_order() == {"plant": 1, "main": 80, "axis": 8, "servo": 1}
    order = update_order(GRAPH)
    swapped = [order[0], order[2], order[1], *order[3:]]
    monkeypatch.setattr(compiled_loop, "ORDER", swapped)
    with pytest.raises(RuntimeError, match="compiled loop runs"):
        compiled_loop.check_order()
    assert all(isinstance(p, Phase) for p in order)


def test_pwm_record_writer_matches_the_generic_serializer():
    """The compiled /scara/pwm writer against scara_record.cdr on random schedules (up to 17 FTIs)."""
    prm = load_robot()
    gen = PwmGenerator(prm)
    tm = templates()
    tmt = (tm.data, tm.offset, tm.length, tm.slots)
    rng = np.random.default_rng(3)
    fbuf = np.empty(1)
    seen = set()
    for trial in range(300):
        duty = rng.uniform(-1.2, 1.2, 4) * (rng.random(4) < 0.9)
        if trial < 2:   # all bridges off (1 FTI) and four distinct pulses (17 FTIs)
            duty = np.zeros(4) if trial == 0 else np.array([0.9, -0.6, 0.3, -0.15])
        sched = gen.schedule(trial, duty.tolist())
        nf = len(sched.starts_ns)
        seen.add(nf)
        starts = np.zeros(17, np.int64)
        codes = np.zeros(17, np.int64)
        starts[:nf] = sched.starts_ns
        codes[:nf] = sched.codes
        buf = np.zeros(4096, np.uint8)
        end = _pwm_msg(buf, 0, 7, trial * 200_000, tmt, nf, starts, codes, np.array(sched.duty), ROW_FLOATS, fbuf,
                       fbuf.view(np.uint8))
        assert bytes(buf[REC_HEADER:end]) == cdr.wire_to_cdr(mf.encode_pwm(sched))
    assert 17 in seen and 1 in seen
