"""Actuator side of the integrated model (Section II.3-4, Eqs. 11-14), numpy.

Motor angle ``theta_m = n q`` (rad; Z: n in rad/m times d3 in m), motor speed ``w = n qd``.
Per axis i, with the link dynamics ``tau = D(q) qdd + H(q, qd) + G(q)`` of Eq. (7)
(:mod:`scara_plant.dynamics`) and the lumped constants ``k = dynamics.constants(params, payload)``:

    K_t I = D_e(q) thm_dd + F_m thm_d + T_d                                   (13, 14)
    D_e   = diag(J_m) + D(q) / (n_i n_j)           (kg m^2, at the motor shaft)
    T_d   = (H(q, qd) + G(q)) / n                  (N m, at the motor shaft)

All viscous losses are lumped at the motor shaft in ``F_m = diag(fm)`` (N m s/rad):

    fm = f_m              motor bearings and brushes (assumed.motor_viscous_friction)
       + b_gear           transmission efficiency as an equivalent viscous loss
                          (MotorParams.gear_loss_Nms, (1 - eta) tau_rated / w_rated)
       + b_joint / n^2    link-side joint friction (assumed.joint_viscous_friction,
                          N m s/rad or N s/m for Z) referred to the motor: b qd / n = b w / n^2

The torque the transmission delivers to the link (Eq. 11's tau_i, reported as joint effort)
is the load of Eq. (7) plus the link-side friction it has to overcome: D qdd + H + G + b_joint qd.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scara_common.params import N_AXES, RobotParams

from scara_plant import dynamics

__all__ = [
    "ActuatorArrays",
    "effective_inertia",
    "t_d",
    "motor_torque",
    "link_torque",
]


@dataclass(frozen=True, eq=False)
class ActuatorArrays:
    """Per-axis actuator constants (shape (4,) float64 each), built once from ``RobotParams``.

    ========= ===================================================== ======================
    n         gear ratio theta_m / q                                rad/rad (Z: rad/m)
    jm        motor rotor inertia J_m                               kg m^2
    fm        lumped viscous loss at the motor shaft F_m (above)    N m s/rad
    kt        torque constant K_t (Eq. 10)                          N m/A
    kb        back-emf constant K_b (Eq. 9; the paper's K_v)        V s/rad
    r         armature resistance R_a                               ohm
    l         armature inductance L_a                               H
    b_joint   link-side viscous joint friction (part of fm)         N m s/rad (Z: N s/m)
    free      1.0 for a moving axis, 0.0 for a locked one           -
    ========= ===================================================== ======================

    A locked axis (mechanical brake / obstacle) has its row of the mechanics removed: its
    theta_m and w stay constant and its back emf is zero (w = 0); its current still obeys Eq. (8).
    """

    n: np.ndarray
    jm: np.ndarray
    fm: np.ndarray
    kt: np.ndarray
    kb: np.ndarray
    r: np.ndarray
    l: np.ndarray  # noqa: E741  (the paper's L_a)
    b_joint: np.ndarray
    free: np.ndarray

    @classmethod
    def from_params(cls, params: RobotParams, locked_axes: Iterable[int] = ()) -> ActuatorArrays:
        """Arrays of ``params``; ``locked_axes``: indices 0..3 (A, B, Z, W) of blocked joints."""
        n = params.motor_array("gear_ratio")
        b_joint = np.array(params.joint_friction, dtype=float)
        fm = params.motor_array("viscous_friction_Nms") + params.motor_array("gear_loss_Nms") + b_joint / n**2
        free = np.ones(N_AXES)
        for i in locked_axes:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < N_AXES:
                raise ValueError(f"locked axis must be an index 0..{N_AXES - 1}, got {i!r}")
            free[int(i)] = 0.0
        arrays = dict(
            n=n,
            jm=params.motor_array("inertia_kgm2"),
            fm=fm,
            kt=params.motor_array("kt_Nm_per_A"),
            kb=params.motor_array("kb_V_s_per_rad"),
            r=params.motor_array("resistance_ohm"),
            l=params.motor_array("inductance_H"),
            b_joint=b_joint,
            free=free,
        )
        for a in arrays.values():
            a.setflags(write=False)
        return cls(**arrays)

    @property
    def locked_axes(self) -> tuple[int, ...]:
        """Indices of the locked axes."""
        return tuple(int(i) for i in np.flatnonzero(self.free == 0.0))


def effective_inertia(arr: ActuatorArrays, q: np.ndarray, k: np.ndarray) -> np.ndarray:
    """D_e(q) = diag(J_m) + D(q) / (n_i n_j), (4, 4) symmetric positive definite (kg m^2), Eq. (13)."""
    de = dynamics.mass_matrix(q, k) / np.outer(arr.n, arr.n)
    de[np.diag_indices(N_AXES)] += arr.jm
    return de


def t_d(arr: ActuatorArrays, q: np.ndarray, qd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """T_d = (H(q, qd) + G(q)) / n, gravity, Coriolis and centrifugal load at the motor (N m), Eq. (13)."""
    return (dynamics.coriolis_centrifugal(q, qd, k) + dynamics.gravity(q, k)) / arr.n


def motor_torque(arr: ActuatorArrays, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Motor torque (N m) for a link motion, Eq. (12): J_m thm_dd + F_m thm_d + (D qdd + H + G) / n.

    ``q`` rad (Z m), ``qd`` rad/s (m/s), ``qdd`` rad/s^2 (m/s^2); thm = n q.
    """
    qdd = np.asarray(qdd, dtype=float)
    qd = np.asarray(qd, dtype=float)
    return arr.jm * arr.n * qdd + arr.fm * arr.n * qd + dynamics.inverse_dynamics(q, qd, qdd, k) / arr.n


def link_torque(arr: ActuatorArrays, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Torque (N m; Z: force N) the transmission delivers to the link: D qdd + H + G + b_joint qd (Eq. 11's tau_i)."""
    return dynamics.inverse_dynamics(q, qd, qdd, k) + arr.b_joint * np.asarray(qd, dtype=float)
