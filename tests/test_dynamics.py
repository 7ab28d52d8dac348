"""Closed-form SCARA dynamics (Eq. 7, scara_plant.dynamics) against an independent recursive
Newton-Euler formulation written here from scratch (3-D, world frame, general rigid bodies).

The RNEA below knows nothing of the lumped constants alpha, beta, delta: it takes a serial chain
of joints (origin, axis, type) and bodies (mass, CoM, full 3x3 inertia about the CoM) and returns
the joint torques/forces. test_urdf.py reuses it on the inertials parsed from the URDF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from scara_common.params import load_robot
from scara_plant import dynamics
from scara_plant.robot import Robot

ROBOT = Robot.default()
P = ROBOT.params


# --------------------------------------------------------------------------- reference RNEA


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    ex, ey, ez = np.eye(3)
    return _rot(ez, y) @ _rot(ey, p) @ _rot(ex, r)


@dataclass
class Body:
    """A joint (in its parent's frame) and the rigid body it carries (in the child frame)."""

    kind: str                      # "revolute" | "prismatic" | "fixed"
    xyz: np.ndarray                # joint origin in the parent frame (m)
    axis: np.ndarray               # joint axis in the joint frame
    mass: float                    # kg
    com: np.ndarray                # CoM in the child frame (m)
    inertia: np.ndarray            # 3x3 about the CoM in the child frame (kg m^2)
    rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))


def rnea(chain: list[Body], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, g: float) -> np.ndarray:
    """Joint torques/forces of a serial chain (one per non-fixed joint, in chain order).

    Gravity g (m/s^2) acts along -z of the base frame (base accelerating upward by g).
    """
    movable = [i for i, b in enumerate(chain) if b.kind != "fixed"]
    dof = {i: n for n, i in enumerate(movable)}
    R, p = np.eye(3), np.zeros(3)
    w, dw, a = np.zeros(3), np.zeros(3), np.array([0.0, 0.0, g])
    states = []
    for i, b in enumerate(chain):
        Rj = R @ rpy_matrix(*b.rpy)
        pj = p + R @ b.xyz
        z = Rj @ (b.axis / np.linalg.norm(b.axis))
        w_p, dw_p = w, dw
        if b.kind == "revolute":
            s, sd, sdd = q[dof[i]], qd[dof[i]], qdd[dof[i]]
            R_new, p_new = Rj @ _rot(b.axis, s), pj
            w, dw = w_p + sd * z, dw_p + sdd * z + np.cross(w_p, sd * z)
            extra = np.zeros(3)
        elif b.kind == "prismatic":
            s, sd, sdd = q[dof[i]], qd[dof[i]], qdd[dof[i]]
            R_new, p_new = Rj, pj + s * z
            extra = 2.0 * np.cross(w_p, sd * z) + sdd * z
        else:
            R_new, p_new = Rj, pj
            extra = np.zeros(3)
        r = p_new - p
        a = a + np.cross(dw_p, r) + np.cross(w_p, np.cross(w_p, r)) + extra
        R, p = R_new, p_new
        rc = R @ b.com
        a_c = a + np.cross(dw, rc) + np.cross(w, np.cross(w, rc))
        Iw = R @ b.inertia @ R.T
        F = b.mass * a_c
        N = Iw @ dw + np.cross(w, Iw @ w)
        states.append((p, z, rc, F, N))
    tau = np.zeros(len(movable))
    f_next, n_next, p_next = np.zeros(3), np.zeros(3), None
    for i in reversed(range(len(chain))):
        p_i, z, rc, F, N = states[i]
        n = N + np.cross(rc, F) + n_next
        if p_next is not None:
            n = n + np.cross(p_next - p_i, f_next)
        f = F + f_next
        if chain[i].kind == "revolute":
            tau[dof[i]] = n @ z
        elif chain[i].kind == "prismatic":
            tau[dof[i]] = f @ z
        f_next, n_next, p_next = f, n, p_i
    return tau


def rnea_mass_matrix(chain: list[Body], q: np.ndarray) -> np.ndarray:
    """D(q) column by column: tau(q, qd=0, qdd=e_j) without gravity."""
    n = len(q)
    return np.column_stack([rnea(chain, q, np.zeros(n), np.eye(n)[j], 0.0) for j in range(n)])


def scara_chain_from_table(payload_kg: float, transverse: tuple[float, float] = (0.37, 0.11)) -> list[Body]:
    """The SCARA built directly from Table 2 / the robot file (not from dynamics.constants).

    I_zz about the CoM: arms m (k^2 - c^2) (k about the joint axis, CoM c along the arm);
    Z, W: m k^2 (CoM on the vertical axis, c below the link frame). ``transverse`` = arbitrary
    ixx, iyy (kg m^2): all rotations are about z, so they must not change the result.
    """
    params = load_robot()
    m = [lk.mass_kg for lk in params.links]
    k = [lk.radius_of_gyration_m for lk in params.links]
    c = [lk.mass_center_m for lk in params.links]
    izz = [m[0] * (k[0] ** 2 - c[0] ** 2), m[1] * (k[1] ** 2 - c[1] ** 2), m[2] * k[2] ** 2, m[3] * k[3] ** 2]
    ex, ez = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    inert = lambda i: np.diag([transverse[0], transverse[1], izz[i]])  # noqa: E731
    return [
        Body("revolute", np.zeros(3), ez, m[0], c[0] * ex, inert(0)),
        Body("revolute", params.a1_m * ex, ez, m[1], c[1] * ex, inert(1)),
        Body("prismatic", params.a2_m * ex, -ez, m[2], -c[2] * ez, inert(2)),
        Body("revolute", np.zeros(3), ez, m[3], -c[3] * ez, inert(3)),
        Body("fixed", -params.d2_m * ez, ez, payload_kg, np.zeros(3), np.zeros((3, 3))),
    ]


def _random_states(rng: np.random.Generator, n: int):
    lo = np.array([j.lower for j in P.joints])
    hi = np.array([j.upper for j in P.joints])
    vmax = np.array([j.max_speed for j in P.joints])
    for _ in range(n):
        q = lo + (hi - lo) * rng.random(4)
        qd = vmax * rng.uniform(-1.5, 1.5, 4)
        qdd = rng.uniform(-30.0, 30.0, 4) * np.array([1.0, 1.0, 0.2, 1.0])
        yield q, qd, qdd, float(rng.uniform(0.0, P.max_payload_kg))


def _assert_close(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-9) -> None:
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * 1e-3 * scale)


# --------------------------------------------------------------------------- tests


def test_rnea_reference_sanity():
    # A single horizontal arm (mass 2 kg at 0.5 m, I_com 0.1) at rest: tau = (I + m r^2) qdd.
    ez, ex = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    arm = [Body("revolute", np.zeros(3), ez, 2.0, 0.5 * ex, np.diag([1.0, 1.0, 0.1]))]
    assert rnea(arm, np.array([0.3]), np.zeros(1), np.array([2.0]), 9.81)[0] == pytest.approx(2 * 0.6)
    # centripetal: spinning at w, the arm's CoM needs m r w^2 inward, no torque
    assert rnea(arm, np.array([0.3]), np.array([3.0]), np.zeros(1), 9.81)[0] == pytest.approx(0.0, abs=1e-15)
    # a vertical prismatic joint pointing down holding 2 kg: force along the axis = -m g
    slider = [Body("prismatic", np.zeros(3), -ez, 2.0, np.zeros(3), np.eye(3))]
    assert rnea(slider, np.zeros(1), np.zeros(1), np.array([1.0]), 9.81)[0] == pytest.approx(2.0 * (1.0 - 9.81))


def test_inverse_dynamics_matches_rnea():
    rng = np.random.default_rng(2024)
    for q, qd, qdd, m in _random_states(rng, 150):
        chain = scara_chain_from_table(m)
        ref = rnea(chain, q, qd, qdd, P.gravity_m_s2)
        _assert_close(ROBOT.inverse_dynamics(q, qd, qdd, payload_kg=m), ref)


def test_terms_match_rnea_separately():
    rng = np.random.default_rng(11)
    z4 = np.zeros(4)
    for q, qd, _qdd, m in _random_states(rng, 50):
        chain = scara_chain_from_table(m)
        _assert_close(ROBOT.mass_matrix(q, payload_kg=m), rnea_mass_matrix(chain, q))
        _assert_close(ROBOT.gravity(q, payload_kg=m), rnea(chain, q, z4, z4, P.gravity_m_s2))
        _assert_close(ROBOT.coriolis_centrifugal(q, qd, payload_kg=m), rnea(chain, q, qd, z4, 0.0))


def test_transverse_inertia_does_not_enter():
    q, qd, qdd = np.array([0.4, -1.1, 0.07, 2.0]), np.array([2.0, -3.0, 0.3, 5.0]), np.array([5.0, 7.0, 1.0, -4.0])
    a = rnea(scara_chain_from_table(1.0, (0.37, 0.11)), q, qd, qdd, 9.81)
    b = rnea(scara_chain_from_table(1.0, (5.0, 0.0)), q, qd, qdd, 9.81)
    np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)


def test_mass_matrix_symmetric_positive_definite():
    rng = np.random.default_rng(3)
    for q, _qd, _qdd, m in _random_states(rng, 500):
        d = ROBOT.mass_matrix(q, payload_kg=m)
        assert np.array_equal(d, d.T)
        assert np.linalg.eigvalsh(d).min() > 0.0
        np.linalg.cholesky(d)
    # the stretched arm (theta2 = 0) and the folded limit are still positive definite
    for t2 in (0.0, P.joints[1].upper, P.joints[1].lower):
        assert np.linalg.eigvalsh(ROBOT.mass_matrix([0.0, t2, 0.0, 0.0], payload_kg=4.0)).min() > 0.0


def test_payload_adds_to_the_carried_mass():
    q = [0.2, 0.9, 0.1, 0.0]
    d0, d4 = ROBOT.mass_matrix(q), ROBOT.mass_matrix(q, payload_kg=4.0)
    assert d4[2, 2] - d0[2, 2] == pytest.approx(4.0)
    # point mass at the tip: 4 kg (a1^2 + a2^2 + 2 a1 a2 cos theta2) on D11
    assert d4[0, 0] - d0[0, 0] == pytest.approx(4.0 * (0.35**2 + 0.3**2 + 2 * 0.35 * 0.3 * math.cos(0.9)))
    assert ROBOT.gravity(q, payload_kg=4.0)[2] == pytest.approx(-(0.3 + 0.97 + 4.0) * 9.81)
    with pytest.raises(ValueError, match="payload"):
        ROBOT.mass_matrix(q, payload_kg=4.5)


def test_christoffel_h_matches_vector_form_and_mass_matrix_derivatives():
    rng = np.random.default_rng(8)
    h = 1e-6
    for q, qd, _qdd, m in _random_states(rng, 50):
        k = dynamics.constants(P, m)
        c = ROBOT.christoffel_h(q, payload_kg=m)
        np.testing.assert_array_equal(c, np.transpose(c, (0, 2, 1)))
        np.testing.assert_allclose(np.einsum("ijk,j,k->i", c, qd, qd),
                                   dynamics.coriolis_centrifugal(q, qd, k), rtol=1e-13, atol=1e-13)
        # Christoffel symbols of the first kind from central differences of D(q)
        dD = np.zeros((4, 4, 4))  # dD[i, j, l] = dD_ij / dq_l
        for ell in range(4):
            e = np.zeros(4)
            e[ell] = h
            dD[:, :, ell] = (ROBOT.mass_matrix(q + e, payload_kg=m) - ROBOT.mass_matrix(q - e, payload_kg=m)) / (2 * h)
        ref = 0.5 * (dD + np.transpose(dD, (0, 2, 1)) - np.transpose(dD, (2, 0, 1)))
        np.testing.assert_allclose(c, ref, atol=1e-8)


def test_joint_friction():
    np.testing.assert_allclose(ROBOT.joint_friction([1.0, -2.0, 0.5, 10.0]), [0.2, -0.2, 2.5, 0.1], rtol=1e-15)


def test_motor_side_delegates_match_eq_12_and_13():
    q, qd, qdd = np.array([0.4, -1.1, 0.07, 2.0]), np.array([2.0, -3.0, 0.3, 5.0]), np.array([5.0, 7.0, 1.0, -4.0])
    n = P.motor_array("gear_ratio")
    jm = P.motor_array("inertia_kgm2")
    fm = P.motor_array("viscous_friction_Nms") + P.motor_array("gear_loss_Nms") + np.array(P.joint_friction) / n**2
    de = ROBOT.effective_inertia(q, payload_kg=2.0)
    _assert_close(de, np.diag(jm) + ROBOT.mass_matrix(q, payload_kg=2.0) / np.outer(n, n))
    td = (ROBOT.coriolis_centrifugal(q, qd, 2.0) + ROBOT.gravity(q, 2.0)) / n
    # Eq. (13): tau_m = D_e thm_dd + F_m thm_d + T_d with thm = n q
    _assert_close(ROBOT.motor_torque(q, qd, qdd, payload_kg=2.0), de @ (n * qdd) + fm * n * qd + td)
