"""Kinematics (Eqs. 1-5) and joint <-> motor <-> encoder conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scara_common import kinematics as kin
from scara_common.kinematics import KinematicsError
from scara_common.params import load_robot

P = load_robot()
A1, A2, D2 = 0.35, 0.30, 0.05  # Table 1 arm lengths, assumed d2 (m)


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    lo = np.array([j.lower for j in P.joints])
    hi = np.array([j.upper for j in P.joints])
    return lo + (hi - lo) * rng.random((n, 4))


# --------------------------------------------------------------------------- forward kinematics


def test_forward_kinematics_hand_values():
    assert kin.forward_kinematics(P, [0.0, 0.0, 0.0, 0.0]) == pytest.approx((0.65, 0.0, -0.05, 0.0), abs=1e-15)
    x, y, z, phi = kin.forward_kinematics(P, [math.pi / 2, -math.pi / 2, 0.1, math.radians(30)])
    assert (x, y, z, phi) == pytest.approx((0.30, 0.35, -0.15, math.radians(30)), abs=1e-15)
    # theta1 = 30 deg, theta2 = 60 deg: tip = a1 (cos30, sin30) + a2 (0, 1)
    x, y, z, phi = kin.forward_kinematics(P, [math.radians(30), math.radians(60), 0.0, -math.radians(90)])
    assert (x, y) == pytest.approx((A1 * math.sqrt(3) / 2, A1 / 2 + A2), abs=1e-15)
    assert phi == pytest.approx(0.0, abs=1e-15) and z == pytest.approx(-D2)


def test_phi_is_yaw_of_paper_rotation_matrix():
    # R_4^0 of Eq. (1): n = (-sin s, cos s, 0), o = (-cos s, -sin s, 0), s = theta1 + theta2 + theta4.
    # Eq. (5) recovers s from atan(n_x / o_x); with the signs kept, s = atan2(-n_x, -o_x).
    rng = np.random.default_rng(5)
    for q in _random_q(rng, 50):
        s = q[0] + q[1] + q[3]
        n_x, o_x = -math.sin(s), -math.cos(s)
        phi = kin.forward_kinematics(P, q)[3]
        assert math.remainder(phi - math.atan2(-n_x, -o_x), 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert phi == s  # continuous, not wrapped


# --------------------------------------------------------------------------- inverse kinematics


@pytest.mark.parametrize("elbow", [+1, -1])
def test_fk_ik_round_trip(elbow):
    rng = np.random.default_rng(42 + elbow)
    qs = _random_q(rng, 2000)
    qs[:, 1] = elbow * np.abs(qs[:, 1])
    qs = qs[np.abs(qs[:, 1]) > 1e-3]  # IK is ill-conditioned at the stretched singularity
    for q in qs:
        pose = kin.forward_kinematics(P, q)
        q_ik = kin.inverse_kinematics(P, *pose, elbow=elbow)
        np.testing.assert_allclose(q_ik, q, rtol=0, atol=1e-9)
        assert np.sign(q_ik[1]) == elbow
        np.testing.assert_allclose(kin.forward_kinematics(P, q_ik), pose, rtol=0, atol=1e-12)


def test_both_elbows_reach_the_same_point():
    pose = kin.forward_kinematics(P, [0.3, 1.0, 0.05, -2.0])
    qr = kin.inverse_kinematics(P, *pose, elbow=+1)
    ql = kin.inverse_kinematics(P, *pose, elbow=-1)
    assert qr[1] == pytest.approx(1.0) and ql[1] == pytest.approx(-1.0)
    np.testing.assert_allclose(kin.forward_kinematics(P, ql), pose, atol=1e-12)
    assert ql[0] + ql[1] + ql[3] == pytest.approx(pose[3], abs=1e-15)


def test_boundary_both_elbows_coincide():
    # Fully stretched arm, |b| = 1 up to rounding: theta2 is ill-conditioned there (an error eps in b
    # gives sqrt(2 eps) ~ 2e-8 rad), but both elbows give the same joints and the same tool point.
    reach = P.a1_m + P.a2_m
    qs = [kin.inverse_kinematics(P, reach, 0.0, -0.1, 0.2, elbow=e) for e in (+1, -1)]
    for q in qs:
        np.testing.assert_allclose(q, [0.0, 0.0, 0.05, 0.2], atol=1e-7)
        np.testing.assert_allclose(kin.forward_kinematics(P, q), (reach, 0.0, -0.1, 0.2), atol=1e-14)
    np.testing.assert_allclose(qs[0], qs[1], atol=1e-7)
    # rounding just beyond |b| = 1 is accepted and never produces NaN: theta2 = 0 exactly
    q = kin.inverse_kinematics(P, reach * (1 + 1e-13), 0.0, -0.1, 0.0)
    assert np.all(np.isfinite(q)) and q[1] == 0.0 and q[0] == 0.0


@pytest.mark.parametrize("point", [(0.6501, 0.0), (0.0, -0.7), (0.01, 0.02), (0.0, 0.0)])
def test_unreachable_point_raises(point):
    with pytest.raises(KinematicsError) as info:
        kin.inverse_kinematics(P, point[0], point[1], -0.1, 0.0)
    msg = str(info.value)
    assert "unreachable" in msg and "annulus [50, 650] mm" in msg and f"x={point[0]!r}" in msg


@pytest.mark.parametrize(
    ("pose", "joint", "words"),
    [
        ((-0.5, 0.0, -0.1, 0.0), "joint_a", ("143.8", "[-120 deg, 120 deg]")),
        ((0.15, 0.0, -0.1, 0.0), "joint_b", ("154.", "[-140 deg, 140 deg]")),
        ((0.65, 0.0, 0.0, 0.0), "joint_z", ("-50 mm", "[0 mm, 150 mm]")),
        ((0.65, 0.0, -0.25, 0.0), "joint_z", ("200 mm", "[0 mm, 150 mm]")),
        ((0.65, 0.0, -0.1, 6.0), "joint_w", ("343.7", "[-300 deg, 300 deg]")),
    ],
)
def test_joint_limit_violation_raises(pose, joint, words):
    with pytest.raises(KinematicsError) as info:
        kin.inverse_kinematics(P, *pose)
    msg = str(info.value)
    assert joint in msg and "outside its limit" in msg
    for w in words:
        assert w in msg, msg


def test_bad_inputs_raise_not_nan():
    with pytest.raises(KinematicsError, match="finite"):
        kin.inverse_kinematics(P, float("nan"), 0.3, -0.1, 0.0)
    with pytest.raises(KinematicsError, match="elbow"):
        kin.inverse_kinematics(P, 0.4, 0.3, -0.1, 0.0, elbow=0)
    with pytest.raises(KinematicsError, match="joint_b"):
        kin.check_joint_limits(P, [0.0, float("inf"), 0.0, 0.0])


def test_check_joint_limits():
    lo = [j.lower for j in P.joints]
    hi = [j.upper for j in P.joints]
    kin.check_joint_limits(P, lo)
    kin.check_joint_limits(P, hi)
    with pytest.raises(KinematicsError) as info:
        kin.check_joint_limits(P, [0.0, 0.0, 0.1501, 0.0], what="waypoint 3")
    msg = str(info.value)
    assert msg.startswith("waypoint 3: joint_z = 150.1 mm") and "150 mm" in msg
    with pytest.raises(KinematicsError, match=r"joint_a = -121 deg"):
        kin.check_joint_limits(P, [math.radians(-121), 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- motor and encoder


def test_joint_to_motor_to_counts_hand_values():
    q = [math.pi / 2, math.radians(1.0), 0.010, math.radians(-30.0)]
    th = kin.joint_to_motor(P, q)
    # A: 100 * pi/2; B: 80 deg; Z: 785.4 rad/m * 0.01 m = 7.854 rad; W: -30 deg * 13.3
    np.testing.assert_allclose(th, [50 * math.pi, math.radians(80.0), 7.854, math.radians(-399.0)], rtol=1e-15)
    # A: 50 pi rad * 4000 / 2 pi = 100000; B: 80/360 * 4000 = 888.9; Z: 7.854 * 2000 / 2 pi = 2500.0058;
    # W: -399/360 * 2000 = -2216.7
    assert kin.motor_to_counts(P, th) == (100000, 888, 2500, -2217)
    assert kin.joint_to_counts(P, q, rounding="floor") == (100000, 888, 2500, -2217)
    assert kin.joint_to_counts(P, q) == (100000, 889, 2500, -2217)
    assert all(type(c) is int for c in kin.joint_to_counts(P, q))
    with pytest.raises(ValueError, match="rounding"):
        kin.joint_to_counts(P, q, rounding="up")


def test_round_half_away_from_zero():
    values = (2.5, -2.5, 0.5, -0.5, 1.49, -1.51, 0.0, 0.49999999999999994, -0.49999999999999994)
    assert [kin.round_half_away(v) for v in values] == [3, -3, 1, -1, 1, -2, 0, 0, 0]


def test_counts_to_motor_and_joint():
    np.testing.assert_allclose(kin.counts_to_motor(P, (100000, 4000, 2000, -500)),
                               [50 * math.pi, 2 * math.pi, 2 * math.pi, -math.pi / 2], rtol=1e-15)
    q = kin.counts_to_joint(P, (100000, 0, 2000, 0))
    np.testing.assert_allclose(q, [math.pi / 2, 0.0, 2 * math.pi / 785.4, 0.0], rtol=1e-15)
    assert q[2] == pytest.approx(8.0e-3, abs=1e-7)  # one Z motor revolution = 8 mm lead


def test_encoder_quantisation_brackets_the_angle():
    rng = np.random.default_rng(7)
    lsb = 2 * math.pi / np.array([4000, 4000, 2000, 2000])
    for q in _random_q(rng, 300):
        th = kin.joint_to_motor(P, q)
        np.testing.assert_allclose(kin.motor_to_joint(P, th), q, rtol=1e-15, atol=1e-18)
        c = kin.motor_to_counts(P, th)
        low = kin.counts_to_motor(P, c)
        assert np.all(low <= th + 1e-12) and np.all(th < low + lsb + 1e-12)
        near = np.array(kin.joint_to_counts(P, q))
        assert np.all(np.abs(near - th / lsb) <= 0.5 + 1e-9)
