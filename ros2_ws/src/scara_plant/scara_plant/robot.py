"""The SCARA as one object: parameters, kinematics (Eqs. 1-5), link-side dynamics (Eq. 7), URDF.

>>> robot = Robot.default()
>>> tau = robot.inverse_dynamics(q, qd, qdd, payload_kg=4.0)      # N m (N for Z)

Joint vector ``q = [theta1 rad, theta2 rad, d3 m (positive DOWN), theta4 rad]``; velocities and
accelerations in rad/s, m/s, rad/s^2, m/s^2. ``payload_kg`` is a point mass held at the tool flange.
Thin wrapper: the physics lives in :mod:`scara_plant.dynamics` and :mod:`scara_common.kinematics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scara_common import kinematics
from scara_common.params import RobotParams, load_robot
from scara_common.urdf import robot_urdf

from scara_plant import actuator, dynamics

ArrayLike = Sequence[float] | np.ndarray

__all__ = ["Robot"]


def _vec(name: str, v: ArrayLike) -> np.ndarray:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (4,):
        raise ValueError(f"{name} must have shape (4,), got {arr.shape}")
    return arr


class Robot:
    """SCARA model built from a :class:`RobotParams` (see module docstring for units)."""

    def __init__(self, params: RobotParams) -> None:
        self._params = params
        self._k0 = dynamics.constants(params, 0.0)
        self._k0.setflags(write=False)
        self._act = actuator.ActuatorArrays.from_params(params)

    @classmethod
    def default(cls) -> Robot:
        """The paper's SCARA (``scara_common/config/scara.yaml``)."""
        return cls(load_robot())

    @classmethod
    def from_yaml(cls, path: str | Path) -> Robot:
        """A robot from another parameter file (raises ``ParameterError``)."""
        return cls(load_robot(path))

    @property
    def params(self) -> RobotParams:
        return self._params

    @property
    def actuators(self) -> actuator.ActuatorArrays:
        """Per-axis actuator constants (:class:`scara_plant.actuator.ActuatorArrays`)."""
        return self._act

    def constants(self, payload_kg: float = 0.0) -> np.ndarray:
        """Lumped dynamic constants ``k`` of :func:`scara_plant.dynamics.constants`."""
        if payload_kg == 0.0:
            return self._k0
        return dynamics.constants(self._params, float(payload_kg))

    # ------------------------------------------------------------------ description

    def urdf(self, payload_kg: float = 0.0) -> str:
        """URDF XML (:func:`scara_common.urdf.robot_urdf`) for /robot_description."""
        return robot_urdf(self._params, payload_kg)

    # ------------------------------------------------------------------ kinematics

    def forward_kinematics(self, q: ArrayLike) -> tuple[float, float, float, float]:
        """Tool pose (x m, y m, z m, phi rad), Eq. (1)."""
        return kinematics.forward_kinematics(self._params, q)

    def inverse_kinematics(self, x: float, y: float, z: float, phi: float, elbow: int = +1) -> np.ndarray:
        """Joint vector (4,) of a tool pose, Eqs. (2)-(5); raises ``KinematicsError``."""
        return kinematics.inverse_kinematics(self._params, x, y, z, phi, elbow)

    # ------------------------------------------------------------------ link-side dynamics, Eq. (7)

    def mass_matrix(self, q: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """D(q), (4, 4) symmetric positive definite (kg m^2; kg for Z)."""
        return dynamics.mass_matrix(_vec("q", q), self.constants(payload_kg))

    def coriolis_centrifugal(self, q: ArrayLike, qd: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """H(q, qd) = sum_jk H_ijk qd_j qd_k, (4,) (N m; N for Z)."""
        return dynamics.coriolis_centrifugal(_vec("q", q), _vec("qd", qd), self.constants(payload_kg))

    def gravity(self, q: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """G(q), (4,) (N m; N for Z): only Z carries weight, G_3 = -M g."""
        return dynamics.gravity(_vec("q", q), self.constants(payload_kg))

    def christoffel_h(self, q: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """H_ijk(q) of Eq. (7), (4, 4, 4)."""
        return dynamics.christoffel_h(_vec("q", q), self.constants(payload_kg))

    def inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Link-side joint torques/force tau = D qdd + H(q, qd) + G(q), Eq. (7), (4,).

        Excludes joint friction (see :meth:`joint_friction`) and everything on the motor side.
        """
        return dynamics.inverse_dynamics(_vec("q", q), _vec("qd", qd), _vec("qdd", qdd), self.constants(payload_kg))

    def joint_friction(self, qd: ArrayLike) -> np.ndarray:
        """Link-side viscous joint friction b_j qd_j, (4,) (N m; N for Z), b from ``joint_friction``."""
        return np.asarray(self._params.joint_friction, dtype=float) * _vec("qd", qd)

    # ------------------------------------------------------------------ motor side, Eqs. (12)-(13)

    def effective_inertia(self, q: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """D_e(q) = diag(J_m) + D(q) / (n_i n_j), (4, 4) at the motor shafts (kg m^2), Eq. (13)."""
        return actuator.effective_inertia(self._act, _vec("q", q), self.constants(payload_kg))

    def t_d(self, q: ArrayLike, qd: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """T_d = (H + G) / n, (4,) gravity, Coriolis and centrifugal load at the motor shafts (N m), Eq. (13)."""
        return actuator.t_d(self._act, _vec("q", q), _vec("qd", qd), self.constants(payload_kg))

    def motor_torque(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Motor-shaft torque (N m) of a link motion, Eq. (12): J_m thm_dd + F_m thm_d + tau / n.

        F_m lumps all viscous losses: motor, transmission efficiency, joint friction (see
        :mod:`scara_plant.actuator`). Equals K_t I_a in steady tracking (Eq. 14).
        """
        return actuator.motor_torque(self._act, _vec("q", q), _vec("qd", qd), _vec("qdd", qdd),
                                     self.constants(payload_kg))

    def link_torque(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Torque/force the transmission delivers to the link: tau (Eq. 7) + joint friction, (4,) (N m; N)."""
        return actuator.link_torque(self._act, _vec("q", q), _vec("qd", qd), _vec("qdd", qdd),
                                    self.constants(payload_kg))
