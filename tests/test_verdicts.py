"""The report's verdict table (scara_design.verdicts): every number comes from summary.json and the
robot file, every status follows its limit."""

from __future__ import annotations

import copy
import math

import pytest
from scara_common.params import AXES, load_robot
from scara_design.verdicts import TCP_SPEC_MM, verdicts, verdicts_html, verdicts_text

RPM = 60 / (2 * math.pi)


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _summary(params) -> dict:
    """Fig. 8-like numbers: A near its limits, the others far from them."""
    return {
        "peak_motor_torque_nm": {"A": 0.97, "B": 0.24, "Z": 0.057, "W": 0.005},
        "rms_motor_torque_nm": {"A": 0.41, "B": 0.10, "Z": 0.017, "W": 0.0015},
        "rated_motor_torque_nm": {a: m.rated_torque_Nm for a, m in zip(AXES, params.motors, strict=True)},
        "peak_joint_speed": {"A": 180.1, "B": 0.96, "Z": 1.8, "W": 3.3},
        "max_following_error_pulses": {"A": 3333, "B": 9, "Z": 4, "W": 2},
        "final_joint_error": {"A": -0.001, "B": 0.0003, "Z": -0.0028, "W": -0.0047},
        "final_tcp_error_mm": 0.0102,
        "faults": [],
    }


def _cells(v, row: str) -> dict:
    r = next(r for r in v.rows if r.name == row)
    return dict(zip(AXES, r.cells, strict=True))


def test_numbers_come_from_the_summary_and_the_robot(params):
    s = _summary(params)
    v = verdicts(s, params, q_final=[math.radians(100), 0.0, 0.0, 0.0])
    kt = params.motor_array("kt_Nm_per_A")
    for i, a in enumerate(AXES):
        cap = params.drive.current_limit_A[i] * kt[i]
        c = _cells(v, "peak torque")[a]
        assert (c.value, c.limit) == (s["peak_motor_torque_nm"][a], pytest.approx(cap))
        assert c.margin_pct == pytest.approx((cap - c.value) / cap * 100)
        c = _cells(v, "RMS torque")[a]
        assert (c.value, c.limit) == (s["rms_motor_torque_nm"][a], s["rated_motor_torque_nm"][a])
        c = _cells(v, "peak motor speed")[a]
        joint = s["peak_joint_speed"][a] * (1e-3 if a == "Z" else math.pi / 180)
        assert c.value == pytest.approx(joint * params.motors[i].gear_ratio * RPM)
        assert c.limit == pytest.approx(params.motors[i].rated_speed_rad_s * RPM)
        c = _cells(v, "following error")[a]
        assert (c.value, c.limit) == (s["max_following_error_pulses"][a],
                                      params.protection.following_error_limit_counts[i])
    je = _cells(v, "final joint error")
    reach_mm = (params.a1_m + params.a2_m) * 1e3      # B = 0: the TCP is a1 + a2 from the A axis
    assert je["A"].value == pytest.approx(math.radians(0.001) * reach_mm)
    assert je["B"].value == pytest.approx(math.radians(0.0003) * params.a2_m * 1e3)
    assert je["Z"].value == pytest.approx(0.0028)
    assert je["W"].status == "-"                       # W turns the tool about the TCP
    assert (v.tcp.value, v.tcp.limit, v.tcp.status) == (0.0102, TCP_SPEC_MM, "pass")
    # A cruises at its rated 3000 rpm and a hair above: a warning, not a failure
    assert _cells(v, "peak motor speed")["A"].status == "warn" and v.status == "warn"
    assert v.warnings() == ["peak motor speed A"] and v.failures() == []


def test_each_limit_turns_its_cell_over(params):
    s = _summary(params)
    kt = params.motor_array("kt_Nm_per_A")
    s["peak_motor_torque_nm"]["B"] = params.drive.current_limit_A[1] * kt[1] * 1.01
    s["rms_motor_torque_nm"]["Z"] = s["rated_motor_torque_nm"]["Z"] * 1.2
    s["peak_joint_speed"]["W"] = params.motors[3].max_speed_rad_s / params.motors[3].gear_ratio * 1.01 * 180 / math.pi
    s["max_following_error_pulses"]["A"] = params.protection.following_error_limit_counts[0] + 1
    s["final_joint_error"]["Z"] = 0.06
    s["final_tcp_error_mm"] = 0.08
    s["faults"] = [{"axis": "B", "kind": "overcurrent", "unit": "servo", "time_s": 0.5},
                   {"axis": None, "kind": "node_died", "unit": "graph", "time_s": 0.7}]
    v = verdicts(s, params)
    assert v.status == "over"
    assert set(v.failures()) == {"peak torque B", "RMS torque Z", "peak motor speed W", "following error A",
                                 "final joint error Z", "faults B", "final TCP error", "1 fault(s) without an axis"}
    assert _cells(v, "peak torque")["B"].margin_pct == pytest.approx(100 * (1 - 1.01))
    assert _cells(v, "faults")["B"].text == "1 (overcurrent)"
    html, text = verdicts_html(v), verdicts_text(v)
    assert "FAIL" in html and "data-status='over'" in html and "node_died" in html
    assert text.startswith("verdict: FAIL")


def test_missing_values_say_no_data(params):
    s = copy.deepcopy(_summary(params))
    del s["peak_motor_torque_nm"]
    s["final_tcp_error_mm"] = None
    v = verdicts(s, params)
    assert all(c.status == "-" and c.text == "no data" for c in _cells(v, "peak torque").values())
    assert v.tcp.status == "-"
