"""SCARA kinematics (Eqs. 1-5) and joint <-> motor <-> encoder conversions. ROS-free.

Joint vector ``q = [theta1 (A, rad), theta2 (B, rad), d3 (Z, m, positive DOWN), theta4 (W, rad)]``.
Tool pose ``(x, y, z, phi)`` in the A-joint frame (m, rad): Eq. (1) gives

    x = a1 cos(theta1) + a2 cos(theta1 + theta2)
    y = a1 sin(theta1) + a2 sin(theta1 + theta2)
    z = -d2 - d3
    phi = theta1 + theta2 + theta4       (tool yaw: atan2(n_x, o_x) of R_4^0, up to the sign
                                          convention of R_4^0; phi is a continuous angle, never wrapped)

Motor angle ``theta_m = n_i q_i`` (rad; Z: n_3 in rad/m times d3 in m). Encoder counts of an
incremental encoder (quadrature x4, 0 at joint zero): ``floor(theta_m * CPR / 2 pi)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from scara_common.converters import round_half_away  # re-exported: one rounding rule everywhere
from scara_common.params import JOINT_NAMES, N_AXES, RobotParams

__all__ = [
    "KinematicsError",
    "LIMIT_TOL",
    "REACH_TOL",
    "forward_kinematics",
    "elbow_position",
    "inverse_kinematics",
    "check_joint_limits",
    "gear_ratios",
    "counts_per_rev",
    "joint_to_motor",
    "motor_to_joint",
    "motor_to_counts",
    "joint_to_counts",
    "counts_to_motor",
    "counts_to_joint",
    "round_half_away",
]

TWO_PI = 2.0 * math.pi
REACH_TOL = 1e-12   # |b| may exceed 1 by this much (rounding) before a point counts as unreachable
LIMIT_TOL = 1e-9    # rad or m a joint may lie outside its range (rounding) before it is a violation


class KinematicsError(ValueError):
    """A pose is unreachable or needs a joint beyond its limit; the message names the joint/point,
    the value and the limit or reason (limits in display units: deg, mm)."""


def _display(params: RobotParams, i: int, value: float) -> str:
    if params.joints[i].prismatic:
        return f"{value * 1e3:.6g} mm"
    return f"{math.degrees(value):.6g} deg"


def _as_q(q: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.shape != (N_AXES,):
        raise KinematicsError(f"joint vector must have shape (4,), got {arr.shape}")
    return arr


def forward_kinematics(params: RobotParams, q: Sequence[float] | np.ndarray) -> tuple[float, float, float, float]:
    """Tool pose ``(x m, y m, z m, phi rad)`` of joint vector ``q`` (Eq. 1)."""
    t1, t2, d3, t4 = (float(v) for v in _as_q(q))
    a1, a2 = params.a1_m, params.a2_m
    t12 = t1 + t2
    x = a1 * math.cos(t1) + a2 * math.cos(t12)
    y = a1 * math.sin(t1) + a2 * math.sin(t12)
    z = -params.d2_m - d3
    return (x, y, z, t12 + t4)


def elbow_position(params: RobotParams, q: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """``(x m, y m)`` of the B joint axis (the end of the first link) for joint vector ``q``."""
    t1 = float(_as_q(q)[0])
    return (params.a1_m * math.cos(t1), params.a1_m * math.sin(t1))


def check_joint_limits(
    params: RobotParams, q: Sequence[float] | np.ndarray, what: str = "", tol: float = LIMIT_TOL
) -> None:
    """Raise :class:`KinematicsError` if a joint of ``q`` is non-finite or outside its range.

    ``tol`` (rad or m) absorbs rounding at a limit. ``what`` prefixes the message (e.g. the point).
    """
    arr = _as_q(q)
    prefix = f"{what}: " if what else ""
    for i, jp in enumerate(params.joints):
        v = float(arr[i])
        if not math.isfinite(v):
            raise KinematicsError(f"{prefix}{jp.name} = {v} is not finite")
        if v < jp.lower - tol or v > jp.upper + tol:
            raise KinematicsError(
                f"{prefix}{jp.name} = {_display(params, i, v)} is outside its limit "
                f"[{_display(params, i, jp.lower)}, {_display(params, i, jp.upper)}]"
            )


def _wrap_pi(a: float) -> float:
    """Angle in (-pi, pi] (rad)."""
    w = math.remainder(a, TWO_PI)
    return math.pi if w == -math.pi else w


def inverse_kinematics(
    params: RobotParams, x: float, y: float, z: float, phi: float, elbow: int = +1
) -> np.ndarray:
    """Joint vector (4,) reaching tool pose ``(x m, y m, z m, phi rad)``, closed form Eqs. (2)-(5).

    ``elbow=+1`` gives theta2 >= 0, ``elbow=-1`` theta2 <= 0 (only these two values; at the
    workspace boundary |b| = 1 both coincide). theta2 = atan2(elbow sqrt(1 - b^2), b) (Eq. 2),
    theta1 = atan2(y, x) - atan2(a2 s2, a1 + a2 c2) (Eq. 3 with its typos corrected), chosen
    among its 2 pi representatives inside the A range (else wrapped to (-pi, pi]),
    d3 = -d2 - z (Eq. 4), theta4 = phi - theta1 - theta2 exactly (Eq. 5; phi is not wrapped).

    Raises :class:`KinematicsError` (never returns NaN) for a non-finite input, an unreachable
    point (|b| > 1 + 1e-12) or a joint beyond its limit.
    """
    if elbow not in (1, -1) or isinstance(elbow, bool):
        raise KinematicsError(f"elbow must be +1 or -1, got {elbow!r}")
    point = f"point (x={x!r} m, y={y!r} m, z={z!r} m, phi={phi!r} rad)"
    for name, v in (("x", x), ("y", y), ("z", z), ("phi", phi)):
        if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v))):
            raise KinematicsError(f"{point}: {name} must be a finite number, got {v!r}")
    x, y, z, phi = float(x), float(y), float(z), float(phi)
    a1, a2 = params.a1_m, params.a2_m
    r2 = x * x + y * y
    b = (r2 - a1 * a1 - a2 * a2) / (2.0 * a1 * a2)
    if abs(b) > 1.0 + REACH_TOL:
        r = math.sqrt(r2)
        raise KinematicsError(
            f"{point} is unreachable: radius {r * 1e3:.6g} mm is outside the annulus "
            f"[{abs(a1 - a2) * 1e3:.6g}, {(a1 + a2) * 1e3:.6g}] mm (b = {b:.12g}, |b| must be <= 1)"
        )
    b = min(1.0, max(-1.0, b))
    s2 = elbow * math.sqrt(max(0.0, 1.0 - b * b))
    theta2 = math.atan2(s2, b)
    theta1 = _wrap_pi(math.atan2(y, x) - math.atan2(a2 * s2, a1 + a2 * b))
    lo, hi = params.joints[0].lower, params.joints[0].upper
    if not lo - LIMIT_TOL <= theta1 <= hi + LIMIT_TOL:
        for alt in (theta1 - TWO_PI, theta1 + TWO_PI):
            if lo - LIMIT_TOL <= alt <= hi + LIMIT_TOL:
                theta1 = alt
                break
    d3 = -params.d2_m - z
    theta4 = phi - theta1 - theta2
    q = np.array([theta1, theta2, d3, theta4])
    check_joint_limits(params, q, what=f"{point}, elbow {elbow:+d}")
    return q


# --------------------------------------------------------------------------- joint <-> motor <-> counts


def gear_ratios(params: RobotParams) -> np.ndarray:
    """n_i = theta_m / q_i per axis (rad/rad; Z rad/m), shape (4,)."""
    return params.motor_array("gear_ratio")


def counts_per_rev(params: RobotParams) -> np.ndarray:
    """Encoder counts per motor revolution per axis (quadrature included), shape (4,)."""
    return params.motor_array("counts_per_rev")


def joint_to_motor(params: RobotParams, q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Motor shaft angles theta_m = n_i q_i (rad), shape (4,). Also maps velocities (rad/s)."""
    return gear_ratios(params) * _as_q(q)


def motor_to_joint(params: RobotParams, theta_m: Sequence[float] | np.ndarray) -> np.ndarray:
    """Joint vector q_i = theta_m,i / n_i (rad; Z m), shape (4,). Also maps velocities."""
    return _as_q(theta_m) / gear_ratios(params)


def _counts(params: RobotParams, theta_m: np.ndarray, rounding: str) -> tuple[int, ...]:
    cpr = counts_per_rev(params)
    out = []
    for i in range(N_AXES):
        v = float(theta_m[i])
        if not math.isfinite(v):
            raise KinematicsError(f"{JOINT_NAMES[i]}: motor angle {v} is not finite")
        c = v * cpr[i] / TWO_PI
        if rounding == "floor":
            out.append(math.floor(c))
        elif rounding == "nearest":
            out.append(round_half_away(c))
        else:
            raise ValueError(f'rounding must be "nearest" or "floor", got {rounding!r}')
    return tuple(out)


def motor_to_counts(params: RobotParams, theta_m: Sequence[float] | np.ndarray) -> tuple[int, ...]:
    """Encoder reading floor(theta_m * CPR / 2 pi) per axis (what an incremental encoder counts)."""
    return _counts(params, _as_q(theta_m), "floor")


def joint_to_counts(
    params: RobotParams, q: Sequence[float] | np.ndarray, rounding: str = "nearest"
) -> tuple[int, ...]:
    """Encoder counts of joint vector ``q``.

    ``rounding="nearest"`` (round half away from zero): setpoints of the main controller.
    ``rounding="floor"``: what the encoder reads, equal to ``motor_to_counts(joint_to_motor(q))``.
    """
    return _counts(params, joint_to_motor(params, q), rounding)


def counts_to_motor(params: RobotParams, counts: Sequence[int] | np.ndarray) -> np.ndarray:
    """Motor angle (rad) of encoder counts: counts * 2 pi / CPR, shape (4,)."""
    return np.asarray(counts, dtype=float).reshape(N_AXES) * TWO_PI / counts_per_rev(params)


def counts_to_joint(params: RobotParams, counts: Sequence[int] | np.ndarray) -> np.ndarray:
    """Joint vector (rad; Z m) of encoder counts, shape (4,)."""
    return motor_to_joint(params, counts_to_motor(params, counts))
