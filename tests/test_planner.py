"""Planner (scara_main.planner): PTP synchronisation and limits, LIN line, CIRC circle, plan-time errors."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scara_common.kinematics import forward_kinematics
from scara_common.params import load_robot
from scara_common.timebase import tick_s
from scara_main.job import load_job
from scara_main.planner import Plan, PlanError

JOBS = Path(__file__).resolve().parents[1] / "ros2_ws/src/scara_main/scara_main/jobs"
TICK = 0.2e-3


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _plan(params, tmp_path, text, name="job.yaml"):
    path = tmp_path / name
    path.write_text(text)
    job = load_job(path, params)
    return Plan(params, job)


def _fk_all(params, q):
    return np.array([forward_kinematics(params, qi) for qi in q])


def _limits(params):
    return (np.array([j.max_speed for j in params.joints]), np.array([j.max_accel for j in params.joints]))


PTP = """\
job: ptp
points:
  a: {joints: [-30, 20, 10, 50]}
  b: {joints: [60, -100, 110, -200]}
start: a
motions:
  - {type: ptp, to: b, speed: SPEED, accel: ACCEL, dwell: 0.1, payload: 2}
settle: 0.2
"""


@pytest.mark.parametrize("speed,accel", [(100, 100), (40, 70), (5, 100)])
def test_ptp_synchronised_and_within_limits(params, tmp_path, speed, accel):
    plan = _plan(params, tmp_path, PTP.replace("SPEED", str(speed)).replace("ACCEL", str(accel)))
    vmax, amax = _limits(params)
    q0 = np.array([math.radians(-30), math.radians(20), 0.010, math.radians(50)])
    q1 = np.array([math.radians(60), math.radians(-100), 0.110, math.radians(-200)])
    t = np.arange(0, plan.duration_s + 0.05, TICK / 4)
    q, qd, qdd = plan.sample(t)
    frac = (q - q0) / (q1 - q0)
    assert np.abs(frac - frac[:, :1]).max() < 1e-12           # same progress on every axis
    assert np.all(np.diff(frac[:, 0]) >= -1e-15)
    ratio_v = np.abs(qd) / (vmax * speed / 100)
    ratio_a = np.abs(qdd) / (amax * accel / 100)
    assert ratio_v.max() <= 1 + 1e-9 and ratio_a.max() <= 1 + 1e-9
    # the slowest axis sets the timing: it (nearly) reaches its speed or acceleration limit
    assert max(ratio_v.max(), ratio_a.max()) > 0.99
    # numerical derivative of the positions agrees with qd (independent of the profile algebra)
    assert np.abs(np.gradient(q, t, axis=0) - qd)[2:-2].max() < 1e-3 * vmax.max()
    # exact ends, dwell holds the target
    assert np.array_equal(plan.sample(0.0)[0], q0)
    seg_end = tick_s(plan.segment_bounds()[0][1])
    assert np.array_equal(plan.sample(seg_end)[0], q1)
    assert np.array_equal(plan.sample(plan.duration_s + 0.1)[0], q1)
    assert plan.payload_at(seg_end + 0.05) == 2.0
    assert plan.motion_index_at(seg_end + 0.05) == 0 and plan.phase_at(seg_end + 0.05) == "dwell"
    assert plan.phase_at(plan.duration_s + 0.1) == "settle"


def test_fig8_duration_hand_computed(params):
    job = load_job(JOBS / "fig8.yaml", params)
    plan = Plan(params, job)
    # V = 0.9 * 200 = 180 deg/s, A = 750 deg/s^2: Ta = 1.5 V/A = 0.36 s, Tc = 100/180 - 0.36 s
    T = 2 * 0.36 + (100 / 180 - 0.36)
    assert plan.duration_ticks == math.ceil(T / TICK)   # 4578 ticks, no dwell
    _, qd, _ = plan.sample(np.arange(0, plan.duration_s, TICK))
    assert np.degrees(np.abs(qd[:, 0])).max() <= 180.0 + 1e-9
    assert np.abs(qd[:, 1:]).max() == 0.0


def test_vectorised_equals_scalar_and_deterministic(params):
    job = load_job(JOBS / "lin_circ.yaml", params)
    p1, p2 = Plan(params, job), Plan(params, job)
    t = np.linspace(-0.1, p1.duration_s + 0.5, 257)
    qa = p1.sample(t)
    qb = p2.sample(t)
    for a, b in zip(qa, qb, strict=True):
        assert np.array_equal(a, b)
    for k in (0, 50, 100, 180, 256):
        for a, s in zip(qa, p1.sample(float(t[k])), strict=True):
            assert np.array_equal(a[k], s)


LIN = """\
job: lin
points:
  a: {xyz: [450, -200, -80, 10]}
  b: {xyz: [380, 250, -160, 70]}
start: a
motions:
  - {type: lin, to: b, speed: 20}
"""


def test_lin_stays_on_straight_line(params, tmp_path):
    plan = _plan(params, tmp_path, LIN)
    p0 = np.array([0.450, -0.200, -0.080])
    p1 = np.array([0.380, 0.250, -0.160])
    t = np.concatenate([np.arange(0, plan.duration_s, 0.016), np.linspace(0, plan.duration_s, 1777)])
    q, qd, qdd = plan.sample(t)
    pose = _fk_all(params, q)
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    rel = pose[:, :3] - p0
    along = rel @ d
    perp = rel - np.outer(along, d)
    assert np.linalg.norm(perp, axis=1).max() < 1e-9          # on the line
    assert along.min() > -1e-12 and along.max() < np.linalg.norm(p1 - p0) + 1e-12
    # phi moves linearly with the same path parameter
    frac = along / np.linalg.norm(p1 - p0)
    assert np.abs(pose[:, 3] - (math.radians(10) + frac * math.radians(60))).max() < 1e-9
    # Cartesian speed limit: 20 % of 3.6 m/s; joint velocities agree with FK differences
    ts = np.linspace(0, plan.duration_s, 20001)
    qs, qds, _ = plan.sample(ts)
    ps = _fk_all(params, qs)
    v_tool = np.linalg.norm(np.gradient(ps[:, :3], ts, axis=0), axis=1)
    assert v_tool.max() <= 0.2 * 3.6 * (1 + 1e-3)
    assert np.abs(np.gradient(qs, ts, axis=0) - qds)[2:-2].max() < 1e-3
    vmax, _ = _limits(params)
    assert (np.abs(qds) / vmax).max() <= 1.0
    assert np.abs(plan.q_end - np.array(load_job(tmp_path / "job.yaml", params).points["b"].q)).max() < 1e-9


def test_lin_pure_rotation(params, tmp_path):
    text = LIN.replace("[380, 250, -160, 70]", "[450, -200, -80, 100]")
    plan = _plan(params, tmp_path, text)
    t = np.linspace(0, plan.duration_s, 501)
    q, qd, _ = plan.sample(t)
    pose = _fk_all(params, q)
    assert np.abs(pose[:, :3] - [0.45, -0.2, -0.08]).max() < 1e-12
    assert np.degrees(np.abs(qd[:, 3])).max() <= 450 * 0.2 * (1 + 1e-9)   # tool rotation at 20 % of W max


CIRC = """\
job: circ
points:
  s: {xyz: [400, -150, -100, 0]}
  v: {xyz: [550, 0, -60, 0]}
  e: {xyz: [400, 150, -100, 45]}
start: s
motions:
  - {type: circ, via: v, to: e, speed: 15, accel: 50}
"""


def test_circ_stays_on_circle_through_via(params, tmp_path):
    plan = _plan(params, tmp_path, CIRC)
    P = np.array([[0.4, -0.15, -0.1], [0.55, 0.0, -0.06], [0.4, 0.15, -0.1]])
    # independent circumcentre: solve |c - Pi|^2 equal, c in the plane of the points
    n = np.cross(P[1] - P[0], P[2] - P[0])
    A = np.array([2 * (P[1] - P[0]), 2 * (P[2] - P[0]), n])
    rhs = np.array([P[1] @ P[1] - P[0] @ P[0], P[2] @ P[2] - P[0] @ P[0], n @ P[0]])
    c = np.linalg.solve(A, rhs)
    R = np.linalg.norm(P[0] - c)
    t = np.concatenate([np.arange(0, plan.duration_s, 0.016), np.linspace(0, plan.duration_s, 2001)])
    pose = _fk_all(params, plan.sample(t)[0])
    assert np.abs(np.linalg.norm(pose[:, :3] - c, axis=1) - R).max() < 1e-9
    assert np.abs((pose[:, :3] - c) @ (n / np.linalg.norm(n))).max() < 1e-9
    assert np.linalg.norm(pose[:, :3] - P[1], axis=1).min() < 2e-3       # passes the via point
    assert np.linalg.norm(pose[-1, :3] - P[2]) < 1e-9


def test_circ_collinear_rejected(params, tmp_path):
    text = CIRC.replace("[550, 0, -60, 0]", "[400, 0, -100, 0]")
    with pytest.raises(PlanError, match=r"motions\[0\] \(circ via v to e\).*collinear"):
        _plan(params, tmp_path, text)


def test_circ_leaving_workspace_rejected(params, tmp_path):
    # circle about (450, 0) mm, radius 220 mm: the arc from -90 deg over 0 deg reaches 670 mm > 650 mm
    c, r = np.array([450.0, 0.0]), 220.0
    pts = [c + r * np.array([math.cos(a), math.sin(a)]) for a in np.radians([-90, 90, 135])]
    text = f"""\
job: out
points:
  s: {{xyz: [{pts[0][0]}, {pts[0][1]}, -100, 0]}}
  v: {{xyz: [{pts[1][0]}, {pts[1][1]}, -100, 0]}}
  e: {{xyz: [{pts[2][0]}, {pts[2][1]}, -100, 0]}}
start: s
motions:
  - {{type: ptp, to: s, speed: 50}}
  - {{type: circ, via: v, to: e, speed: 5}}
"""
    with pytest.raises(PlanError, match=r"motions\[1\] \(circ via v to e\): leaves the workspace"):
        _plan(params, tmp_path, text)


def test_lin_joint_limit_violation_named(params, tmp_path):
    # the line x = 220 mm passes at 220 mm from the A axis, which needs |B| > 140 deg
    text = """\
job: lim
points:
  a: {xyz: [220, -150, -100, 0]}
  b: {xyz: [220, 150, -100, 0]}
start: a
motions:
  - {type: lin, to: b, speed: 5}
"""
    with pytest.raises(PlanError, match=r"motions\[0\] \(lin to b\): joint_b = .* outside its limit") as exc:
        _plan(params, tmp_path, text)
    assert exc.value.line == 7


def test_lin_joint_speed_violation_named(params, tmp_path):
    text = """\
job: fast
points:
  a: {xyz: [600, -200, -100, 0]}
  b: {xyz: [0, 600, -100, 0]}
start: a
motions:
  - {type: lin, to: b, speed: 100}
"""
    with pytest.raises(PlanError, match=r"motions\[0\] \(lin to b\): joint_a would need .* maximum speed"):
        _plan(params, tmp_path, text)
    # a little below the speed the message suggests, the motion is accepted
    with pytest.raises(PlanError) as exc:
        _plan(params, tmp_path, text)
    suggested = float(re.search(r"reduce speed to about ([0-9.]+) %", str(exc.value)).group(1))
    assert 0 < suggested < 100
    _plan(params, tmp_path, text.replace("speed: 100", f"speed: {0.9 * suggested:.3f}"))


def test_lin_elbow_change_rejected(params, tmp_path):
    text = """\
job: elbow
points:
  a: {xyz: [400, 100, -100, 0], elbow: right}
  b: {xyz: [400, -100, -100, 0], elbow: left}
start: a
motions:
  - {type: lin, to: b, speed: 10}
"""
    with pytest.raises(PlanError, match=r"motions\[0\] \(lin to b\): .*elbow"):
        _plan(params, tmp_path, text)
    _plan(params, tmp_path, text.replace("type: lin", "type: ptp"))   # a PTP may change the elbow


def test_shipped_jobs_plan(params):
    for name in ("fig7", "fig8", "lin_circ"):
        plan = Plan(params, load_job(JOBS / f"{name}.yaml", params))
        vmax, amax = _limits(params)
        t = np.arange(0, plan.duration_s, TICK)
        q, qd, qdd = plan.sample(t)
        assert (np.abs(qd) / vmax).max() <= 1 + 1e-9
        lo = np.array([j.lower for j in params.joints])
        hi = np.array([j.upper for j in params.joints])
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    fig7 = Plan(params, load_job(JOBS / "fig7.yaml", params))
    assert all(s.payload_kg == 4.0 for s in fig7.segments)


@pytest.mark.parametrize("speed, accel", [(2.2250738585e-313, 1.0), (1.0, 2.2250738585e-313), (1.0e-4, 100.0)])
def test_vanishing_speed_or_accel_is_a_plan_error(params, tmp_path, speed, accel):
    # found by hypothesis: a denormal speed (% of maximum) passed the job check and overflowed the
    # profile (tc = inf) with a bare ValueError instead of naming the motion
    text = ("job: t\npoints:\n  p0: {joints: [0.0, 0.0, 0.0, 0.0]}\n  p1: {joints: [0.0, 0.0, 0.0, 1.0]}\n"
            f"start: p0\nmotions:\n  - {{type: ptp, to: p1, speed: {speed!r}, accel: {accel!r}}}\n")
    with pytest.raises(PlanError, match=r"motions\[0\] \(ptp to p1\).*(longer than 600 s|no finite profile)"):
        _plan(params, tmp_path, text)
