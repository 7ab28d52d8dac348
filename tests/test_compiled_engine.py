"""Fast engine (scara_engine.compiled): the reference engine's bag byte for byte, kernels vs the cores."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from scara_common.params import DEFAULT_PATH, load_robot
from scara_common.records import Sensors
from scara_common.timebase import MAIN_TICKS, POSITION_TICKS
from scara_design.summary import summarize_run
from scara_engine.compiled import FastLoop, run_compiled
from scara_engine.inprocess import build_cores, run_inprocess
from scara_main.controller import from_job_file
from scara_record import bag
from scara_record import cdr as messages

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
def test_fig8_bag_identical_to_reference(tmp_path, mode):
    fast = _same_run(tmp_path, FIG8, mode)
    assert fast.fallback is None          # the compiled path made the bag, not the rerun


def test_short_job_identical_and_block_boundaries(tmp_path, monkeypatch):
    # blocks of 2000 ticks: the loop state crosses block boundaries (the job has 1360 ticks -> one
    # boundary only with a smaller block; 2000 is the smallest legal block, so also run fig8 partly)
    import scara_engine.compiled as fe

    monkeypatch.setattr(fe, "BLOCK_TICKS", 2000)
    fast = _same_run(tmp_path / "short", SHORT, "switched")
    assert fast.fallback is None
    fast = _same_run(tmp_path / "part", FIG8, "switched", end_tick=4321)
    assert fast.fallback is None


def test_faulted_run_falls_back_and_is_identical(tmp_path):
    text = DEFAULT_PATH.read_text()
    assert "following_error_limit_counts: [5600, 5600, 3200, 900]" in text
    robot = tmp_path / "tight.yaml"
    robot.write_text(text.replace("following_error_limit_counts: [5600, 5600, 3200, 900]",
                                  "following_error_limit_counts: [3, 3, 3, 3]"))
    prm = load_robot(robot)
    fast = _same_run(tmp_path, SHORT, "switched", params=prm, robot_file=robot)
    assert fast.fallback is not None and fast.fallback.startswith("following_error")


def test_templates_match_the_generic_serializer():
    """The pwm writer of the kernel against scara_record.cdr on random schedules (incl. 17 FTIs)."""
    from scara_common import msgfields as wire
    from scara_engine import compiled_loop as fk
    from scara_engine.compiled import templates

    prm, plan, _ = from_job_file(FIG8)
    cores = build_cores(prm, plan)
    tm = templates()
    rng = np.random.default_rng(3)
    fbuf = np.empty(1)
    for trial in range(300):
        duty = rng.uniform(-1.2, 1.2, 4) * (rng.random(4) < 0.9)
        if trial == 0:
            duty = np.array([0.3, -0.5, 0.7, -0.1])
        sched = cores.servo.pwm.schedule(trial, duty.tolist())
        nf = len(sched.starts_ns)
        starts = np.zeros(17, np.int64)
        rows = np.zeros((17, 4), np.int64)
        starts[:nf] = sched.starts_ns
        rows[:nf] = sched.states
        buf = np.zeros(4096, np.uint8)
        end = fk._pwm_msg(buf, 0, 7, trial * 200_000, tm.data, tm.offset, tm.length, nf, starts, rows,
                          np.array(sched.duty), fbuf, fbuf.view(np.uint8))
        want = messages.wire_to_cdr(wire.encode_pwm(sched))
        assert bytes(buf[fk.REC_HEADER:end]) == want
        # and the kernel's own PWM generator gives the same schedule
        d_out, s_out, r_out = np.empty(4), np.zeros(17, np.int64), np.zeros((17, 4), np.int64)
        n2 = fk._pwm(duty, _loop_constants(cores)[1], _loop_constants(cores)[2], d_out, s_out, r_out)
        assert n2 == nf and tuple(s_out[:nf]) == sched.starts_ns
        assert [tuple(r) for r in r_out[:nf].tolist()] == [tuple(r) for r in sched.states]
        assert tuple(d_out) == sched.duty


def _loop_constants(cores):
    from scara_engine.compiled import _constants

    return _constants(cores)


def test_kernel_steps_equal_the_cores_on_random_inputs():
    """Closed loop from a random plant state and random setpoints: every sensed value, D/A command,
    current command and PWM schedule of the kernel equals the Python cores' (axis, servo, plant)."""
    prm, plan, _ = from_job_file(FIG8)
    rng = np.random.default_rng(11)
    ticks = 480
    cores = build_cores(prm, plan)
    y = cores.plant.state
    y[0:4] = rng.uniform(-3, 3, 4)             # currents A
    lo = np.array([j.lower for j in prm.joints])
    hi = np.array([j.upper for j in prm.joints])
    y[4:8] = cores.plant.actuator.n * rng.uniform(0.7 * lo + 0.3 * hi, 0.3 * lo + 0.7 * hi)  # motor angles rad
    y[8:12] = rng.uniform(-30, 30, 4)          # motor speeds rad/s
    cores.plant.set_state(y)
    cores.axis._start_counts = cores.plant.sense(0).counts   # S_-1 where the robot is
    cores.axis.reset()
    start = np.array(cores.axis._start_counts)
    sp = start + np.cumsum(rng.integers(-400, 400, (ticks // MAIN_TICKS + 1, 4)), axis=0)
    kdyn = np.array([cores.plant._k] * (len(sp) + 1))
    loop = FastLoop(cores, sp, kdyn)
    last, trip, _, out = loop.run(0, ticks, ticks)
    assert trip == 0 and last == ticks - 1
    axis, servo, plant = cores.axis, cores.servo, cores.plant
    from scara_common.records import Setpoint

    for k in range(ticks):
        s = plant.sense(k)
        assert s.counts == tuple(int(v) for v in out["sens"][k, :4])
        assert s.current_adc == tuple(int(v) for v in out["sens"][k, 4:])
        volts = None
        if k % POSITION_TICKS == 0:
            n = k // MAIN_TICKS
            setp = Setpoint(k, tuple(int(v) for v in sp[n]), 0.0, (0.0,) * 4, (0.0,) * 4) \
                if k % MAIN_TICKS == 0 else None
            cmd = axis.step(k, s.counts, setp)
            row = out["spd"][k // POSITION_TICKS]
            assert cmd.da_code == tuple(int(v) for v in row[:4]) and tuple(cmd.volts) == tuple(row[4:])
            volts = cmd.volts
        sched = servo.step(k, Sensors(k, s.counts, s.current_adc), volts)
        nf = int(out["nfti"][k])
        assert sched.starts_ns == tuple(out["starts"][k, :nf].tolist())
        assert sched.states == tuple(tuple(r) for r in out["rows"][k, :nf].tolist())
        assert sched.duty == tuple(out["duty"][k].tolist())
        if k % servo.speed_ticks == 0:
            row = out["cc"][k // servo.speed_ticks]
            assert servo.speed_rad_s.tolist() == row[:4].tolist()
            assert servo.current_command_A.tolist() == row[4:].tolist()
        plant.advance(k, sched)
    assert plant.state.tolist() == loop.y.tolist()


def test_scratch_reuses_pages_but_never_carries_contents_over():
    from scara_engine.compiled import scratch

    a = scratch("t_reuse", (100, 4))
    a[:] = 7.0
    b = scratch("t_reuse", (10, 4))          # smaller: the same memory, zeroed
    assert np.shares_memory(a, b) and b.shape == (10, 4) and not b.any()
    c = scratch("t_reuse", (200, 4))         # larger: new memory
    assert not np.shares_memory(a, c) and not c.any()
    raw = scratch("t_raw", (16,), np.uint8, zero=False)
    assert raw.dtype == np.uint8 and raw.shape == (16,)
    assert scratch("t_reuse", (3,), np.int64).dtype == np.int64   # one pool per dtype
