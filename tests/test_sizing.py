"""Motor sizing (scara_design.sizing): Eq. (12) along a planned move by hand, verdicts, gear scan."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scara_common.params import KGF_CM_TO_NM, RPM_TO_RAD_S, load_robot
from scara_design import sizing

P = load_robot()


def _hand_profile(t: float, dist: float, v: float, ta: float, tc: float) -> tuple[float, float, float]:
    """Third-order rest-to-rest profile (Section III.1) written out by hand: (p, v, a)."""
    T = 2 * ta + tc
    if t <= 0:
        return 0.0, 0.0, 0.0
    if t < ta:
        s = t / ta
        return v * ta * (s**3 - s**4 / 2), v * (3 * s**2 - 2 * s**3), v / ta * 6 * s * (1 - s)
    if t < ta + tc:
        return v * ta / 2 + v * (t - ta), v, 0.0
    if t < T:
        p, vel, acc = _hand_profile(T - t, dist, v, ta, tc)
        return dist - p, vel, -acc
    return dist, 0.0, 0.0


def _a_move(theta2: float, dist: float = 1.2, v: float = 2.0, ta: float = 0.3):
    tc = dist / v - ta

    def sample(t):
        p, vel, acc = _hand_profile(t, dist, v, ta, tc)
        return (np.array([p, theta2, 0.02, 0.0]), np.array([vel, 0, 0, 0.0]), np.array([acc, 0, 0, 0.0]))

    return sample, 2 * ta + tc


def test_a_axis_torque_matches_hand_calculation():
    theta2, payload = 0.7, 2.5
    sample, T = _a_move(theta2)
    t, q, qd, qdd = sizing.sample_plan(sample, T + 0.1)
    assert len(t) == round((T + 0.1) * 1000) + 1 and t[1] == 1e-3
    res = sizing.size_trajectory(P, t, q, qd, qdd, payload)

    # by hand from the parameter file (paper units), Table 2 + assumed
    m = [16.81, 8.71, 0.3, 0.97]
    k = [0.290, 0.201, 0.126, 0.009]
    c = [0.203, 0.162, 0.025, 0.075]
    a1, a2 = 0.350, 0.300
    i_com = [m[0] * (k[0] ** 2 - c[0] ** 2), m[1] * (k[1] ** 2 - c[1] ** 2), m[2] * k[2] ** 2, m[3] * k[3] ** 2]
    m_tip = m[2] + m[3] + payload
    # D11 = sum of link inertias about the A axis at theta2 (parallel axis), D21 = those about B
    d11 = (i_com[0] + m[0] * c[0] ** 2
           + i_com[1] + m[1] * (a1**2 + c[1] ** 2 + 2 * a1 * c[1] * math.cos(theta2))
           + i_com[2] + i_com[3] + m_tip * (a1**2 + a2**2 + 2 * a1 * a2 * math.cos(theta2)))
    d21 = (i_com[1] + m[1] * (c[1] ** 2 + a1 * c[1] * math.cos(theta2))
           + i_com[2] + i_com[3] + m_tip * (a2**2 + a1 * a2 * math.cos(theta2)))
    beta = a1 * (m[1] * c[1] + m_tip * a2)
    n_a, n_b = 100.0, 80.0
    jm_a, fm_a = 1.0e-4, 2.0e-5
    b_gear_a = (1 - 0.80) * 6.5 * KGF_CM_TO_NM / (3000 * RPM_TO_RAD_S)
    b_joint_a = 0.2
    jm_b = 0.7e-4
    for tk in (0.1, 0.25, 0.45, T - 0.1):
        j = int(round(tk * 1000))
        p_, vel, acc = _hand_profile(t[j], 1.2, 2.0, 0.3, 1.2 / 2.0 - 0.3)
        tau_link_a = d11 * acc + b_joint_a * vel                       # H1 = 0 (theta2 fixed)
        tau_m_a = jm_a * n_a * acc + (fm_a + b_gear_a) * n_a * vel + tau_link_a / n_a   # Eq. (12)
        tau_link_b = d21 * acc + beta * math.sin(theta2) * vel**2       # coupling + centrifugal
        tau_m_b = jm_b * n_b * 0.0 + tau_link_b / n_b
        assert res.torque_Nm[j, 0] == pytest.approx(tau_m_a, rel=1e-9, abs=1e-12)
        assert res.torque_Nm[j, 1] == pytest.approx(tau_m_b, rel=1e-9, abs=1e-12)
        assert res.speed_rad_s[j, 0] == pytest.approx(n_a * vel, rel=1e-12, abs=1e-12)
        assert res.power_W[j, 0] == pytest.approx(tau_m_a * n_a * vel, rel=1e-9, abs=1e-12)
    # Z holds the tip mass against gravity: -M g / n3 at the motor, constant
    assert np.allclose(res.torque_Nm[:, 2], -m_tip * 9.81 / 785.4, rtol=1e-9)
    a = res.axes[0]
    assert a.peak_torque_Nm == pytest.approx(np.max(np.abs(res.torque_Nm[:, 0])))
    assert a.rms_torque_Nm == pytest.approx(math.sqrt(np.mean(res.torque_Nm[:, 0] ** 2)))
    assert a.peak_capacity_Nm == pytest.approx(16.0 * 1.21 * KGF_CM_TO_NM)
    assert a.rated_torque_Nm == pytest.approx(6.5 * KGF_CM_TO_NM)
    assert a.peak_speed_rad_s == pytest.approx(200.0, rel=1e-9)    # n V at cruise
    assert math.isnan(res.axes[3].n_opt)                           # W does not move


def test_verdicts_on_made_up_numbers():
    assert sizing.verdict(peak_Nm=1.0, rms_Nm=0.3, rated_Nm=0.5, capacity_Nm=1.5) == "fits"
    assert sizing.verdict(peak_Nm=1.0, rms_Nm=0.6, rated_Nm=0.5, capacity_Nm=1.5) == "over rated RMS"
    assert sizing.verdict(peak_Nm=1.6, rms_Nm=0.6, rated_Nm=0.5, capacity_Nm=1.5) == "over peak"
    assert sizing.verdict(peak_Nm=1.6, rms_Nm=0.1, rated_Nm=0.5, capacity_Nm=1.5) == "over peak"
    assert sizing.verdict(peak_Nm=1.5, rms_Nm=0.5, rated_Nm=0.5, capacity_Nm=1.5) == "fits"   # at the limit
    assert sizing.speed_verdict(300.0, 314.0, 50.0, 60.0) == "fits"
    assert sizing.speed_verdict(320.0, 314.0, 50.0, 60.0) == "over rated speed"
    assert sizing.speed_verdict(300.0, 314.0, 61.0, 60.0) == "over bus voltage"


def test_gear_scan_finds_inertia_match():
    # pure inertia: tau_m = J_m n qdd + J_L qdd / n is smallest at n = sqrt(J_L / J_m)
    jm, jl = 1e-4, 0.9
    qdd = np.array([0.0, 5.0, -5.0, 2.0])
    grid, peaks, n_opt, peak, at_bound = sizing.gear_scan(jm * qdd, jl * qdd, 50.0)
    assert not at_bound
    assert n_opt == pytest.approx(math.sqrt(jl / jm), rel=1e-3)
    assert peak == pytest.approx(5.0 * 2 * math.sqrt(jm * jl), rel=1e-6)
    assert np.all(peaks >= peak - 1e-12)
    # a pure holding load (c only) falls as 1/n: the minimum is at the top of the scan
    _, _, n_hold, _, at_bound = sizing.gear_scan(np.zeros(3), np.array([1.0, 1.0, 1.0]), 10.0)
    assert at_bound and n_hold == pytest.approx(100.0)


def test_outputs_written(tmp_path):
    sample, T = _a_move(0.3)
    t, q, qd, qdd = sizing.sample_plan(sample, T)
    res = sizing.size_trajectory(P, t, q, qd, qdd, 0.0)
    paths = sizing.write_outputs(res, tmp_path)
    assert paths["csv"].read_text().splitlines()[0].split(",") == list(sizing.COLUMNS)
    assert len(paths["csv"].read_text().splitlines()) == 5
    for k in ("png", "gear_png"):
        assert paths[k].read_bytes()[:4] == b"\x89PNG"
    assert "verdict" in sizing.table_text(res)
    # only A moves: the other axes have no gear scan -> "-" in the table, null in strict JSON, empty in CSV
    import csv
    import json

    table = sizing.table_text(res).splitlines()
    assert "nan" not in "\n".join(table).lower()
    rows = {line.split()[0]: line for line in table[2:6]}
    assert rows["W"].split()[9:11] == ["-", "-"] and rows["A"].split()[9] != "-"
    data = json.loads(paths["json"].read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert [a["n_opt"] is None for a in data["axes"]] == [False, True, True, True]
    with paths["csv"].open() as fh:
        cells = [r["n_opt"] for r in csv.DictReader(fh)]
    assert cells[0] != "" and cells[1:] == ["", "", ""]


def test_size_job_with_payload_override(tmp_path):
    job = tmp_path / "aw.yaml"
    job.write_text(
        "job: aw\npoints:\n  p0: {joints: [-20.0, 30.0, 10.0, 0.0]}\n  p1: {joints: [40.0, 30.0, 10.0, 90.0]}\n"
        "start: p0\nmotions:\n  - {type: ptp, to: p1, speed: 80, accel: 70, payload: 0.5}\nsettle: 0.1\n")
    payload = 3.0
    res = sizing.size_job(job, payload_kg=payload)
    from scara_main.job import load_job
    from scara_main.planner import Plan  # the plan only supplies (q, qd, qdd); the torque is by hand

    plan = Plan(P, load_job(job, P))
    assert res.t_s[-1] == pytest.approx(plan.duration_s, abs=1e-3)
    assert np.all(res.payload_kg == payload)
    m = [16.81, 8.71, 0.3, 0.97]
    k = [0.290, 0.201, 0.126, 0.009]
    c = [0.203, 0.162, 0.025, 0.075]
    a1, a2, th2 = 0.350, 0.300, math.radians(30.0)
    i4 = m[3] * k[3] ** 2
    m_tip = m[2] + m[3] + payload
    d11 = (m[0] * k[0] ** 2 + m[1] * (k[1] ** 2 - c[1] ** 2)
           + m[1] * (a1**2 + c[1] ** 2 + 2 * a1 * c[1] * math.cos(th2))
           + m[2] * k[2] ** 2 + i4 + m_tip * (a1**2 + a2**2 + 2 * a1 * a2 * math.cos(th2)))
    kt_w = 0.59 * KGF_CM_TO_NM
    for tk in (0.05, 0.2, res.t_s[-1] * 0.8):
        j = int(round(tk * 1000))
        q, qd, qdd = plan.sample(res.t_s[j])
        assert q[1] == pytest.approx(th2) and qd[1] == 0.0
        tau_a = d11 * qdd[0] + i4 * qdd[3] + 0.2 * qd[0]
        tau_w = i4 * (qdd[0] + qdd[3]) + 0.01 * qd[3]
        b_gear_a = 0.2 * 6.5 * KGF_CM_TO_NM / (3000 * RPM_TO_RAD_S)
        b_gear_w = 0.15 * 1.9 * KGF_CM_TO_NM / (3000 * RPM_TO_RAD_S)
        exp_a = 1.0e-4 * 100 * qdd[0] + (2.0e-5 + b_gear_a) * 100 * qd[0] + tau_a / 100
        exp_w = 0.3e-4 * 13.3 * qdd[3] + (0.6e-5 + b_gear_w) * 13.3 * qd[3] + tau_w / 13.3
        assert res.torque_Nm[j, 0] == pytest.approx(exp_a, rel=1e-9, abs=1e-12)
        assert res.torque_Nm[j, 3] == pytest.approx(exp_w, rel=1e-9, abs=1e-12)
    assert res.axes[3].peak_capacity_Nm == pytest.approx(9.5 * kt_w)
    with pytest.raises(ValueError, match="payload"):
        sizing.size_job(job, payload_kg=4.5)
