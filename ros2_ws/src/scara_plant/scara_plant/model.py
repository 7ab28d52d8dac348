"""Integrated dynamic model F(Y, V_a) of Eq. (22) and its RK4 integration: the numpy reference.

State ``Y`` (12,) = [I_a (4, A), theta_m (4, rad), thetadot_m (4, rad/s)], input ``V_a`` (4, V):

    dI/dt       = (V_a - K_b w - R_a I) / L_a                          (15, 18)
    dtheta_m/dt = w                                                    (21)
    dw/dt       = D_e(theta_m / n)^-1 (K_t I - F_m w - T_d)            (19, 20)

with w = thetadot_m, D_e, F_m, T_d from :mod:`scara_plant.actuator` (the paper writes K_v for
K_b and F_c for F_m). A locked axis (``arr.free[i] == 0``) has w_i = 0 in every term,
dtheta_i = dw_i = 0, and its row and column of D_e removed.

Integration: one classical fourth-order Runge-Kutta step per fine time interval (FTI) of a
:class:`~scara_common.records.PwmSchedule`, V_a held constant over it (Section IV, Fig. 5);
FTI lengths come from integer nanoseconds. Averaged mode: one step over the whole period at
the period's mean applied voltage. :mod:`scara_plant.fast` is the compiled twin of this module.
"""

from __future__ import annotations

import numpy as np
from scara_common.records import PwmSchedule

from scara_plant.actuator import ActuatorArrays, effective_inertia, t_d

__all__ = [
    "N_STATE",
    "derivative",
    "rk4_step",
    "fti_durations_ns",
    "integrate_schedule",
    "averaged_voltage",
    "integrate_averaged",
]

N_STATE = 12
NS = 1e-9  # s per ns


def derivative(y: np.ndarray, va: np.ndarray, arr: ActuatorArrays, k: np.ndarray) -> np.ndarray:
    """F(Y, V_a) of Eq. (22): dY/dt (12,) for state ``y`` (12,) and armature voltages ``va`` (4,) V."""
    y = np.asarray(y, dtype=float)
    i_a, th, w = y[0:4], y[4:8], y[8:12]
    free = arr.free
    w = w * free
    q = th / arr.n
    qd = w / arr.n
    di = (np.asarray(va, dtype=float) - arr.kb * w - arr.r * i_a) / arr.l
    de = effective_inertia(arr, q, k)
    rhs = arr.kt * i_a - arr.fm * w - t_d(arr, q, qd, k)
    if not free.all():
        locked = free == 0.0
        de[locked, :] = 0.0
        de[:, locked] = 0.0
        de[locked, locked] = 1.0
        rhs = np.where(locked, 0.0, rhs)
    dw = np.linalg.solve(de, rhs)
    return np.concatenate([di, w, dw])


def rk4_step(y: np.ndarray, va: np.ndarray, dt: float, arr: ActuatorArrays, k: np.ndarray) -> np.ndarray:
    """One classical RK4 step of length ``dt`` (s) with ``va`` (4,) V held constant; returns Y(t + dt)."""
    y = np.asarray(y, dtype=float)
    k1 = derivative(y, va, arr, k)
    k2 = derivative(y + 0.5 * dt * k1, va, arr, k)
    k3 = derivative(y + 0.5 * dt * k2, va, arr, k)
    k4 = derivative(y + dt * k3, va, arr, k)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def fti_durations_ns(schedule: PwmSchedule, tick_ns: int) -> list[int]:
    """Length (integer ns) of each FTI: starts_ns[j + 1] - starts_ns[j], the last one up to ``tick_ns``."""
    starts = list(schedule.starts_ns) + [tick_ns]
    return [int(starts[j + 1]) - int(starts[j]) for j in range(len(schedule.starts_ns))]


def integrate_schedule(
    y: np.ndarray, schedule: PwmSchedule, dcv: float, tick_ns: int, arr: ActuatorArrays, k: np.ndarray
) -> np.ndarray:
    """Y at the end of the period: one RK4 step per FTI j with V_a = states[j] * DCV (V)."""
    y = np.asarray(y, dtype=float)
    for dur_ns, state in zip(fti_durations_ns(schedule, tick_ns), schedule.states, strict=True):
        y = rk4_step(y, np.asarray(state, dtype=float) * dcv, dur_ns * NS, arr, k)
    return y


def averaged_voltage(schedule: PwmSchedule, dcv: float, tick_ns: int) -> np.ndarray:
    """Mean applied voltage (4,) V over the period: sum_j states[j] * length_j / tick_ns * DCV.

    The weighted sum is exact in integer ns; only the final scaling rounds.
    """
    durs = fti_durations_ns(schedule, tick_ns)
    on_ns = [sum(int(s[i]) * d for s, d in zip(schedule.states, durs, strict=True)) for i in range(4)]
    return np.array(on_ns, dtype=float) * dcv / tick_ns


def integrate_averaged(
    y: np.ndarray, schedule: PwmSchedule, dcv: float, tick_ns: int, arr: ActuatorArrays, k: np.ndarray
) -> np.ndarray:
    """Averaged mode: one RK4 step over ``tick_ns`` at :func:`averaged_voltage` of the schedule."""
    return rk4_step(y, averaged_voltage(schedule, dcv, tick_ns), tick_ns * NS, arr, k)
