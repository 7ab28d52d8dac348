"""The paper's cases (Section V) on the in-process engine, checked from the recorded bag.

Fig. 8: A axis 0 -> 100 deg. Fig. 7: full range of every joint at maximum speed with 4 kg,
A-motor torque vs the inverse dynamics of the RECORDED motion. LIN and CIRC: the tool stays
on its path. Every check uses the plan (scara_main.planner) or the robot model
(scara_plant.robot) as the independent reference.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scara_bringup.cli import default_job
from scara_common import records as c
from scara_common.kinematics import forward_kinematics
from scara_common.timebase import TICK_NS
from scara_design.summary import summarize_run
from scara_engine.inprocess import run_inprocess
from scara_main.controller import from_job_file
from scara_plant.robot import Robot
from scara_record import bag

JOBS = default_job().parent
TICK_S = TICK_NS * 1e-9


def _run(tmp_path_factory, name: str):
    params, plan, _ = from_job_file(JOBS / f"{name}.yaml")
    res = run_inprocess(JOBS / f"{name}.yaml", out_dir=tmp_path_factory.mktemp(name), progress=False)
    summarize_run(res)
    t, q, qd, _ = bag.joint_state_arrays(res.bag, c.TOPIC_JOINT_STATES)
    print(f"\n{name}: sim {res.summary['sim_time_s']:.3f} s, wall {res.wall_time_s:.2f} s, "
          f"RTF {res.summary['real_time_factor']:.3f}")
    return params, plan, res, t, q, qd


@pytest.fixture(scope="module")
def fig8(tmp_path_factory):
    return _run(tmp_path_factory, "fig8")


@pytest.fixture(scope="module")
def fig7(tmp_path_factory):
    return _run(tmp_path_factory, "fig7")


@pytest.fixture(scope="module")
def lin_circ(tmp_path_factory):
    return _run(tmp_path_factory, "lin_circ")


def _tool_mm(params, q: np.ndarray) -> np.ndarray:
    return np.array([forward_kinematics(params, qi)[:3] for qi in np.atleast_2d(q)]) * 1e3


# --------------------------------------------------------------------------- Fig. 8


def test_fig8_follows_the_plan(fig8):
    """|theta_d - theta| of A stays within the P position loop's lag.

    With w_d = Kp e (Table 4: Ki = 0) the error obeys de/dt = -Kp e + d theta_d/dt, so
    e ~ tau qd_d - tau^2 qdd_d with tau = 1/Kp (1/30 s: ~6 deg at 180 deg/s). Bound: that
    expression's maximum over the plan + 10 % (inner-loop lag) + 0.01 deg.
    """
    params, plan, res, t, q, _ = fig8
    q_des, qd_des, qdd_des = plan.sample(t)
    tau = 1.0 / params.gains.position_kp[0]
    bound = np.abs(tau * qd_des[:, 0] - tau**2 * qdd_des[:, 0]).max() * 1.1 + math.radians(0.01)
    err = np.abs(q_des[:, 0] - q[:, 0])
    print(f"fig8: max |theta_d - theta|_A = {math.degrees(err.max()):.3f} deg (bound {math.degrees(bound):.3f})")
    assert err.max() < bound
    # the other axes stand still (reaction torques move them by a few counts only)
    assert np.abs(q[:, [1, 3]] - plan.q_start[[1, 3]]).max() < math.radians(0.1)
    assert abs(q[:, 2] - plan.q_start[2]).max() < 0.1e-3
    assert not res.interrupted


def test_fig8_speed_never_above_200_deg_s(fig8):
    params, _, _, _, _, qd = fig8
    peak = math.degrees(np.abs(qd[:, 0]).max())
    assert peak <= math.degrees(params.joints[0].max_speed) == pytest.approx(200.0)
    assert peak > 150.0  # and it does run fast (90 % of 200 deg/s)


def test_fig8_stops_within_0_05_mm(fig8):
    params, plan, res, _, q, qd = fig8
    err_mm = np.linalg.norm(_tool_mm(params, q[-1]) - _tool_mm(params, plan.q_end))
    print(f"fig8: final TCP error {err_mm * 1e3:.2f} um")
    assert err_mm < 0.05
    assert res.summary["final_tcp_error_mm"] == pytest.approx(err_mm, abs=1e-9)
    assert abs(math.degrees(qd[-1, 0])) < 0.5  # at rest


# --------------------------------------------------------------------------- Fig. 7


def test_fig7_runs_full_range(fig7):
    params, plan, res, t, q, qd = fig7
    assert not res.interrupted and res.summary["end_tick"] == res.end_tick
    lo = [j.lower for j in params.joints]
    hi = [j.upper for j in params.joints]
    reached = [(q[:, i].min() - lo[i], hi[i] - q[:, i].max()) for i in range(4)]
    tol = [math.radians(0.05), math.radians(0.05), 0.05e-3, math.radians(0.05)]
    for i in range(4):
        assert max(reached[i]) < tol[i], f"axis {i} did not cover its range: {reached[i]}"
    peak = np.abs(qd).max(axis=0)
    print(f"fig7: peak joint speeds A, B, Z (mm/s), W (deg/s): "
          f"{(peak * np.array([180 / math.pi, 180 / math.pi, 1e3, 180 / math.pi])).round(2)}")
    # "at maximum speed": every motion is speed 100, so the plan runs each joint at its Table 1
    # maximum, and the robot follows it there: within 1 % (measured 0.1-0.3 % above, the speed
    # loop's overshoot while the position loop's lag closes)
    vmax = np.array([j.max_speed for j in params.joints])
    plan_peak = np.abs(plan.sample(t)[1]).max(axis=0)      # (the profile is stretched to whole ticks: <= max)
    assert np.all(plan_peak <= vmax * (1 + 1e-12)) and np.allclose(plan_peak, vmax, rtol=1e-3, atol=0)
    assert np.all(np.abs(peak / vmax - 1.0) < 0.01), peak / vmax


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    k = np.ones(n) / n
    return np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), 0, x)


def test_fig7_a_torque_matches_inverse_dynamics_of_recorded_motion(fig7):
    """K_t I_a of the A motor vs Eq. (12) of the recorded q, qd, qdd (qdd by differentiation).

    Both signals are smoothed over 9 ms (9 samples at 1 kHz): that removes the 10 kHz current
    ripple (sampled at the tick instant, so aliased into the record), the current dither the
    speed loop makes from its one-count speed quantum (2 pi / (4000 * 1 ms) = 1.6 rad/s ->
    Kp_speed * 1.6 rad/s ~ 1.3 A on A) and the noise of differentiating qd. Per motion, the
    RMS and the peak of the smoothed torques agree within 5 % of the value + 1 % of the rated
    torque (absolute floor for the near-zero holding torque while the other axes move).
    """
    params, plan, res, t, q, qd = fig7
    _, _, _, tau_m = bag.joint_state_arrays(res.bag, c.TOPIC_MOTOR_STATES)
    pl = bag.read_bag(res.bag, [c.TOPIC_PAYLOAD])[c.TOPIC_PAYLOAD]
    pl_t = np.array([ns for ns, _ in pl]) / 1e9
    pl_kg = np.array([m.position[0] for _, m in pl])
    payload = pl_kg[np.searchsorted(pl_t, t + 1e-12, side="right") - 1]
    assert payload.max() == pytest.approx(4.0)
    dt = np.diff(t)
    assert np.allclose(dt, dt[0])
    qdd = np.gradient(qd, dt[0], axis=0)
    robot = Robot(params)
    model = np.array([robot.motor_torque(q[i], qd[i], qdd[i], payload[i]) for i in range(len(t))])
    rec_a, mod_a = _smooth(tau_m, 9)[:, 0], _smooth(model, 9)[:, 0]
    rated = params.motors[0].rated_torque_Nm
    rows = []
    for start, _, end in plan.segment_bounds():
        sel = (t >= start * TICK_S) & (t < max(end, start + 1) * TICK_S)
        rms_r, rms_m = np.sqrt(np.mean(rec_a[sel] ** 2)), np.sqrt(np.mean(mod_a[sel] ** 2))
        pk_r, pk_m = np.abs(rec_a[sel]).max(), np.abs(mod_a[sel]).max()
        rows.append((rms_r, rms_m, pk_r, pk_m))
        assert abs(rms_r - rms_m) <= 0.05 * rms_m + 0.01 * rated
        assert abs(pk_r - pk_m) <= 0.05 * pk_m + 0.01 * rated
    print("fig7 A torque per motion (rms rec/model, peak rec/model) N m:",
          "; ".join(f"{a:.3f}/{b:.3f}, {c_:.3f}/{d:.3f}" for a, b, c_, d in rows))
    print(f"fig7 A peak {res.summary['peak_motor_torque_nm']['A']:.3f} N m, rms "
          f"{res.summary['rms_motor_torque_nm']['A']:.3f} N m, rated {rated:.3f} N m")
    # the A axis move (first motion) is where the A torque peaks (Fig. 7)
    assert rows[0][2] == max(r[2] for r in rows)


# --------------------------------------------------------------------------- LIN / CIRC


def _path_bound_mm(params, plan, seg: int) -> float:
    """1/2 tau^2 max |J(q_d) qdd_d| + 0.05 mm: off-path residual of the position-loop lag.

    e ~ tau qd_d - tau^2 qdd_d (see fig8) means q ~ q_d(t - tau) + tau^2/2 qdd_d: a pure delay
    keeps the tool on the path, the remainder moves it by at most J tau^2/2 qdd_d.
    The 0.05 mm covers encoder quantisation and settling (Table 1 repeatability +-0.02 mm).
    """
    tau = 1.0 / params.gains.position_kp[0]
    start, stop, _ = plan.segment_bounds()[seg]
    tt = np.arange(start, stop, 10) * TICK_S
    q, _, qdd = plan.sample(tt)
    h = 1e-7
    worst = 0.0
    for qk, ak in zip(q, qdd, strict=True):
        jac = np.zeros((3, 4))
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = h
            jac[:, j] = (_tool_mm(params, qk + dq)[0] - _tool_mm(params, qk - dq)[0]) / (2 * h)
        worst = max(worst, float(np.linalg.norm(jac @ ak)))
    return 0.5 * tau**2 * worst + 0.05


def _window(plan, t, seg):
    start, _, end = plan.segment_bounds()[seg]
    tick = np.rint(t / TICK_S).astype(int)
    return (tick >= start) & (tick <= end)


def test_lin_keeps_tool_on_the_line(lin_circ):
    params, plan, _, t, q, _ = lin_circ
    seg = next(i for i, m in enumerate(plan.job.motions) if m.type == "lin")
    m = plan.job.motions[seg]
    p0 = np.array(plan.job.points[plan.job.motions[seg - 1].to].pose[:3]) * 1e3
    p1 = np.array(plan.job.points[m.to].pose[:3]) * 1e3
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    p = _tool_mm(params, q[_window(plan, t, seg)])
    d = p - p0
    cross = np.linalg.norm(d - np.outer(d @ u, u), axis=1).max()
    bound = _path_bound_mm(params, plan, seg)
    print(f"LIN: max distance from the line {cross:.3f} mm (bound {bound:.3f} mm)")
    assert cross < bound
    along = d @ u
    assert along.min() > -0.2 and along.max() > np.linalg.norm(p1 - p0) - 0.2  # covers the line, end to end


def _circumcentre(a: np.ndarray, b: np.ndarray, c_: np.ndarray) -> np.ndarray:
    """Centre of the circle through three points (2-D)."""
    m = np.array([b - a, c_ - a]) * 2.0
    rhs = np.array([b @ b - a @ a, c_ @ c_ - a @ a])
    return np.linalg.solve(m, rhs)


def test_circ_keeps_tool_on_the_circle(lin_circ):
    params, plan, _, t, q, _ = lin_circ
    seg = next(i for i, m in enumerate(plan.job.motions) if m.type == "circ")
    m = plan.job.motions[seg]
    pts = plan.job.points
    a = np.array(pts[plan.job.motions[seg - 1].to].pose[:3]) * 1e3
    v = np.array(pts[m.via].pose[:3]) * 1e3
    b = np.array(pts[m.to].pose[:3]) * 1e3
    centre = _circumcentre(a[:2], v[:2], b[:2])
    radius = np.linalg.norm(a[:2] - centre)
    p = _tool_mm(params, q[_window(plan, t, seg)])
    radial = np.abs(np.linalg.norm(p[:, :2] - centre, axis=1) - radius).max()
    height = np.abs(p[:, 2] - a[2]).max()
    bound = _path_bound_mm(params, plan, seg)
    print(f"CIRC: max radial deviation {radial:.3f} mm, height {height:.4f} mm (bound {bound:.3f} mm)")
    assert radial < bound and height < bound
    # it passes the via point's side: the tool reaches within 1 mm of the via point
    assert np.linalg.norm(p - v, axis=1).min() < 1.0


def test_lin_circ_job_ends_home(lin_circ):
    params, plan, res, _, q, _ = lin_circ
    assert np.linalg.norm(_tool_mm(params, q[-1]) - _tool_mm(params, plan.q_end)) < 0.05
    assert Path(res.summary["bag"]).is_dir()


# --------------------------------------------------------------------------- every shipped job


@pytest.mark.parametrize("name", sorted(p.stem for p in JOBS.glob("*.yaml")))
def test_shipped_jobs_trip_nothing(request, name):
    """Normal runs trip no protection (docs/faults.md): summary.json ``faults`` is empty, ``tripped`` false.
    (Each shipped job has its fixture above: a new job without one fails here.)"""
    _, _, res, _, _, _ = request.getfixturevalue(name)
    assert res.summary["faults"] == [] and res.summary["tripped"] is False
    assert not res.interrupted and res.summary["end_tick"] == res.end_tick
