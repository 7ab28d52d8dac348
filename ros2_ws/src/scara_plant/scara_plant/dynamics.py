"""SCARA manipulator dynamics in closed form: D(q), H(q, qd), G(q) of Eq. (7).

Derived by the Lagrange formulation (Eq. 6) for the four bodies plus a point payload
(derivation in docs/model.md, checked against an independent numerical Lagrangian in
tests/test_dynamics.py). All rotations are about the vertical axis, so only each
body's mass, CoM distance and I_zz about the CoM enter.

Joint vector q = [theta1 (A, rad), theta2 (B, rad), d3 (Z, m, positive DOWN), theta4 (W, rad)].

Lumped constants (array ``k``; see :func:`constants`):

====== ===================================================================== =======
k[0]   alpha = I1 + m1 r1^2 + I2 + m2 (a1^2 + r2^2) + I3 + I4 + M (a1^2 + a2^2) kg m^2
k[1]   beta  = a1 (m2 r2 + M a2)                                                 kg m^2
k[2]   delta = I2 + m2 r2^2 + I3 + I4 + M a2^2                                   kg m^2
k[3]   I4    = I_zz,com of the W link                                            kg m^2
k[4]   M     = m3 + m4 + m_payload (mass carried vertically by Z)                kg
k[5]   g     = gravity                                                           m/s^2
====== ===================================================================== =======

Then  D11 = alpha + 2 beta cos(theta2),  D12 = delta + beta cos(theta2),  D22 = delta,
D14 = D24 = D44 = I4,  D33 = M;
H = [-beta sin(theta2) (2 qd1 qd2 + qd2^2),  beta sin(theta2) qd1^2,  0,  0];
G = [0, 0, -M g, 0]  (Z positive down: potential -M g d3).

The functions take and return plain floats/arrays; :func:`inverse_dynamics_terms` is plain
float arithmetic that numba compiles as it stands and numpy evaluates element-wise.
"""

from __future__ import annotations

import math

import numpy as np
from scara_common.params import RobotParams

N_DYN_CONSTANTS = 6


def constants(params: RobotParams, payload_kg: float = 0.0) -> np.ndarray:
    """Lumped dynamic constants ``k`` (see module docstring) for a payload in kg."""
    if not (math.isfinite(payload_kg) and 0.0 <= payload_kg <= params.max_payload_kg + 1e-12):
        raise ValueError(f"payload must be 0..{params.max_payload_kg} kg, got {payload_kg}")
    l1, l2, l3, l4 = params.links
    a1, a2 = params.a1_m, params.a2_m
    m_tip = l3.mass_kg + l4.mass_kg + payload_kg
    i_upper = l2.izz_com_kgm2 + l3.izz_com_kgm2 + l4.izz_com_kgm2
    alpha = (
        l1.izz_com_kgm2 + l1.mass_kg * l1.mass_center_m**2
        + i_upper + l2.mass_kg * (a1**2 + l2.mass_center_m**2)
        + m_tip * (a1**2 + a2**2)
    )
    beta = a1 * (l2.mass_kg * l2.mass_center_m + m_tip * a2)
    delta = i_upper + l2.mass_kg * l2.mass_center_m**2 + m_tip * a2**2
    return np.array([alpha, beta, delta, l4.izz_com_kgm2, m_tip, params.gravity_m_s2])


def mass_matrix(q: np.ndarray, k: np.ndarray) -> np.ndarray:
    """D(q), 4x4 symmetric positive definite (kg m^2, kg for Z)."""
    c2 = math.cos(q[1])
    d11 = k[0] + 2.0 * k[1] * c2
    d12 = k[2] + k[1] * c2
    i4 = k[3]
    return np.array(
        [
            [d11, d12, 0.0, i4],
            [d12, k[2], 0.0, i4],
            [0.0, 0.0, k[4], 0.0],
            [i4, i4, 0.0, i4],
        ]
    )


def coriolis_centrifugal(q: np.ndarray, qd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """H(q, qd) = sum_jk H_ijk qd_j qd_k (N m, N for Z)."""
    h = k[1] * math.sin(q[1])
    return np.array([-h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]), h * qd[0] * qd[0], 0.0, 0.0])


def gravity(q: np.ndarray, k: np.ndarray) -> np.ndarray:
    """G(q): only the Z axis carries weight; the force that holds it is -M g (N)."""
    return np.array([0.0, 0.0, -k[4] * k[5], 0.0])


def christoffel_h(q: np.ndarray, k: np.ndarray) -> np.ndarray:
    """H_ijk(q) of Eq. (7) as a (4, 4, 4) array, symmetric in j, k."""
    h = k[1] * math.sin(q[1])
    out = np.zeros((4, 4, 4))
    out[0, 0, 1] = out[0, 1, 0] = -h
    out[0, 1, 1] = -h
    out[1, 0, 0] = h
    return out


def inverse_dynamics_terms(q1, qd0, qd1, qdd0, qdd1, qdd2, qdd3, k):  # noqa: ANN001, ANN201 (numba-compilable)
    """tau = D(q) qdd + H(q, qd) + G(q) of Eq. (7) written out (floats in, four floats out).

    The one formula of the inverse dynamics (``inverse_dynamics`` and the compiled plant kernel
    evaluate this very source): plain float arithmetic in a fixed order, so the result is the same
    bits on every machine (a BLAS matrix-vector product sums in a CPU-dependent order).
    ``q1`` = theta2 (rad), ``qd*`` rad/s (Z m/s), ``qdd*`` rad/s^2 (Z m/s^2), ``k`` of :func:`constants`.
    """
    c2 = np.cos(q1)     # np.cos/np.sin: also element-wise over arrays of samples (same values as math's)
    h = k[1] * np.sin(q1)
    d11 = k[0] + 2.0 * k[1] * c2
    d12 = k[2] + k[1] * c2
    i4 = k[3]
    tau0 = d11 * qdd0 + d12 * qdd1 + i4 * qdd3 - h * (2.0 * qd0 * qd1 + qd1 * qd1)
    tau1 = d12 * qdd0 + k[2] * qdd1 + i4 * qdd3 + h * qd0 * qd0
    tau2 = k[4] * qdd2 - k[4] * k[5]
    tau3 = i4 * qdd0 + i4 * qdd1 + i4 * qdd3
    return tau0, tau1, tau2, tau3


def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """tau = D(q) qdd + H(q, qd) + G(q), Eq. (7) (N m; Z N), shape (4,)."""
    qd = np.asarray(qd, float)
    qdd = np.asarray(qdd, float)
    return np.array([float(x) for x in inverse_dynamics_terms(
        float(q[1]), float(qd[0]), float(qd[1]), float(qdd[0]), float(qdd[1]), float(qdd[2]), float(qdd[3]), k)])
