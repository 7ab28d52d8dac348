"""Compiled twin of :mod:`scara_plant.model`: one numba call integrates a whole 0.2 ms period.

Same maths as the reference (Eq. 22, classical RK4 per fine time interval, V_a constant over
each), written as scalar code. The 4x4 solve of Eq. (20) exploits the structure of D_e:
Z (index 2) is decoupled (D_e,3j = 0 for j != 3), the remaining A, B, W block is a symmetric
positive definite 3x3 solved by an explicit LDL^T factorisation. A locked axis gets an
identity row/column and a zero right-hand side, exactly as in the reference.

Kernels take the packed actuator array ``P = arr.packed`` (9, 4), rows
[n, jm, fm, kt, kb, r, l, b_joint, free], and the dynamic constants ``k`` (6,) of
:func:`scara_plant.dynamics.constants`. Compiled with ``cache=True`` (needs a writable
NUMBA_CACHE_DIR or package directory).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scara_common.msgfields import BRIDGE_ROWS
from scara_common.records import PwmSchedule

from scara_plant.actuator import ActuatorArrays

__all__ = [
    "derivative_kernel",
    "integrate_period",
    "averaged_period",
    "schedule_arrays",
    "integrate_schedule_fast",
    "integrate_averaged_fast",
    "ROW_TABLE",
    "ROW_CODE",
    "integrate_period_coded",
    "averaged_period_coded",
]

_NS = 1e-9
_NM = 14  # length of the constant vector of _mech_constants


@numba.njit(cache=True, fastmath=False)
def derivative_kernel(y, va, p, k, out):  # pragma: no cover - compiled
    """dY/dt of Eq. (22) into ``out`` (12,); ``va`` (4,) V, ``p`` packed actuator arrays."""
    m = np.empty(_NM)
    _mech_constants(p, k, m)
    _derivative(y, va, p, m, out)


@numba.njit(cache=True, fastmath=False)
def _mech_constants(p, k, m):  # pragma: no cover - compiled
    """Constant parts of D_e and T_d for one payload and locking, into ``m`` (_NM,).

    D_e of the A, B, W block (indices 0, 1, 3) with c2 = cos(q_B): a = m0 + m1 c2,
    b = m2 + m3 c2, c = m4, d = m5, e = m6, f = m7; Z (decoupled): m8. A locked axis gets a unit
    diagonal and zero coupling. m9 unused, m10 = 1/n_A, m11 = 1/n_B, m12 = beta (k[1]),
    m13 = G_Z / n_Z (N m). H_A = -beta s2 (2 qd_A qd_B + qd_B^2), H_B = beta s2 qd_A^2.
    """
    n0 = p[0, 0]
    n1 = p[0, 1]
    n2 = p[0, 2]
    n3 = p[0, 3]
    f0 = p[8, 0]
    f1 = p[8, 1]
    f2 = p[8, 2]
    f3 = p[8, 3]
    i4 = k[3]
    m[0] = (p[1, 0] + k[0] / (n0 * n0)) * f0 + (1.0 - f0)
    m[1] = 2.0 * k[1] / (n0 * n0) * f0
    m[2] = k[2] / (n0 * n1) * f0 * f1
    m[3] = k[1] / (n0 * n1) * f0 * f1
    m[4] = i4 / (n0 * n3) * f0 * f3
    m[5] = (p[1, 1] + k[2] / (n1 * n1)) * f1 + (1.0 - f1)
    m[6] = i4 / (n1 * n3) * f1 * f3
    m[7] = (p[1, 3] + i4 / (n3 * n3)) * f3 + (1.0 - f3)
    m[8] = (p[1, 2] + k[4] / (n2 * n2)) * f2 + (1.0 - f2)
    m[9] = 0.0
    m[10] = 1.0 / n0
    m[11] = 1.0 / n1
    m[12] = k[1]
    m[13] = -k[4] * k[5] / n2


@numba.njit(inline="always", fastmath=False)
def _rhs(y0, y1, y2, y3, y5, y8, y9, y10, y11, va, p, m):  # pragma: no cover - compiled
    """dY/dt of Eq. (22) from the scalars of Y it depends on; returns the 12 derivatives.

    Scalar form (inlined into its callers, so the state stays in registers): about 2x faster than
    reading and writing (12,) arrays per stage, with the same operations in the same order.
    """
    w0 = y8 * p[8, 0]
    w1 = y9 * p[8, 1]
    w2 = y10 * p[8, 2]
    w3 = y11 * p[8, 3]
    # electrical part, Eq. (18)
    e0 = (va[0] - p[4, 0] * w0 - p[5, 0] * y0) / p[6, 0]
    e1 = (va[1] - p[4, 1] * w1 - p[5, 1] * y1) / p[6, 1]
    e2 = (va[2] - p[4, 2] * w2 - p[5, 2] * y2) / p[6, 2]
    e3 = (va[3] - p[4, 3] * w3 - p[5, 3] * y3) / p[6, 3]
    # link side: q_B = theta_mB / n_B enters D and H; qd = w / n
    inv0 = m[10]
    inv1 = m[11]
    q1 = y5 * inv1
    qd0 = w0 * inv0
    qd1 = w1 * inv1
    c2 = math.cos(q1)
    hs = m[12] * math.sin(q1)
    # right-hand side K_t I - F_m w - T_d (zero on locked axes)
    r0 = (p[3, 0] * y0 - p[2, 0] * w0 + hs * (2.0 * qd0 * qd1 + qd1 * qd1) * inv0) * p[8, 0]
    r1 = (p[3, 1] * y1 - p[2, 1] * w1 - hs * qd0 * qd0 * inv1) * p[8, 1]
    r2 = (p[3, 2] * y2 - p[2, 2] * w2 - m[13]) * p[8, 2]
    r3 = (p[3, 3] * y3 - p[2, 3] * w3) * p[8, 3]
    # LDL^T of the A, B, W block [[a, b, c], [b, d, e], [c, e, f]]; Z is decoupled
    a = m[0] + m[1] * c2
    b = m[2] + m[3] * c2
    c = m[4]
    l21 = b / a
    l31 = c / a
    dd2 = m[5] - l21 * b
    l32 = (m[6] - l31 * b) / dd2
    dd3 = m[7] - l31 * c - l32 * l32 * dd2
    z2 = r1 - l21 * r0
    z3 = r3 - l31 * r0 - l32 * z2
    x3 = z3 / dd3
    x2 = z2 / dd2 - l32 * x3
    return e0, e1, e2, e3, w0, w1, w2, w3, r0 / a - l21 * x2 - l31 * x3, x2, r2 / m[8], x3


@numba.njit(cache=True, fastmath=False)
def _derivative(y, va, p, m, out):  # pragma: no cover - compiled
    """dY/dt of Eq. (22) into ``out`` with the constants ``m`` of :func:`_mech_constants`."""
    d = _rhs(y[0], y[1], y[2], y[3], y[5], y[8], y[9], y[10], y[11], va, p, m)
    for i in range(12):
        out[i] = d[i]


@numba.njit(cache=True, fastmath=False)
def _rk4(y, va, dt, p, m):  # pragma: no cover - compiled
    """One classical RK4 step of length dt (s) in place on ``y`` (12,), V_a = ``va`` held constant."""
    y0, y1, y2, y3, y4, y5 = y[0], y[1], y[2], y[3], y[4], y[5]
    y6, y7, y8, y9, y10, y11 = y[6], y[7], y[8], y[9], y[10], y[11]
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = _rhs(y0, y1, y2, y3, y5, y8, y9, y10, y11, va, p, m)
    h = 0.5 * dt
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = _rhs(
        y0 + h * a0, y1 + h * a1, y2 + h * a2, y3 + h * a3, y5 + h * a5, y8 + h * a8, y9 + h * a9,
        y10 + h * a10, y11 + h * a11, va, p, m)
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11 = _rhs(
        y0 + h * b0, y1 + h * b1, y2 + h * b2, y3 + h * b3, y5 + h * b5, y8 + h * b8, y9 + h * b9,
        y10 + h * b10, y11 + h * b11, va, p, m)
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11 = _rhs(
        y0 + dt * c0, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3, y5 + dt * c5, y8 + dt * c8, y9 + dt * c9,
        y10 + dt * c10, y11 + dt * c11, va, p, m)
    s = dt / 6.0
    y[0] = y0 + s * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
    y[1] = y1 + s * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    y[2] = y2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    y[3] = y3 + s * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    y[4] = y4 + s * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
    y[5] = y5 + s * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
    y[6] = y6 + s * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
    y[7] = y7 + s * (a7 + 2.0 * b7 + 2.0 * c7 + d7)
    y[8] = y8 + s * (a8 + 2.0 * b8 + 2.0 * c8 + d8)
    y[9] = y9 + s * (a9 + 2.0 * b9 + 2.0 * c9 + d9)
    y[10] = y10 + s * (a10 + 2.0 * b10 + 2.0 * c10 + d10)
    y[11] = y11 + s * (a11 + 2.0 * b11 + 2.0 * c11 + d11)


@numba.njit(cache=True, fastmath=False)
def integrate_period(y0, starts_ns, states, tick_ns, dcv, p, k):  # pragma: no cover - compiled
    """Y (12,) at the end of the period: one RK4 step per FTI j, V_a = states[j] * dcv.

    ``starts_ns`` int64 (nfti,) offsets from the tick, ``states`` int (nfti, 4), ``tick_ns`` int.
    """
    y = y0.copy()
    m = np.empty(_NM)
    _mech_constants(p, k, m)
    va = np.empty(4)
    nfti = starts_ns.shape[0]
    for j in range(nfti):
        end = starts_ns[j + 1] if j + 1 < nfti else tick_ns
        dt = (end - starts_ns[j]) * _NS
        for i in range(4):
            va[i] = states[j, i] * dcv
        _rk4(y, va, dt, p, m)
    return y


@numba.njit(cache=True, fastmath=False)
def averaged_period(y0, starts_ns, states, tick_ns, dcv, p, k):  # pragma: no cover - compiled
    """Averaged mode: one RK4 step over tick_ns at the mean applied voltage (integer-exact weighting)."""
    y = y0.copy()
    m = np.empty(_NM)
    _mech_constants(p, k, m)
    va = np.empty(4)
    nfti = starts_ns.shape[0]
    for i in range(4):
        on_ns = 0
        for j in range(nfti):
            end = starts_ns[j + 1] if j + 1 < nfti else tick_ns
            on_ns += states[j, i] * (end - starts_ns[j])
        va[i] = float(on_ns) * dcv / tick_ns
    _rk4(y, va, tick_ns * _NS, p, m)
    return y


#: (81, 4) int64: the bridge-state rows of scara_common.msgfields.BRIDGE_ROWS in their order;
#: ``ROW_CODE[id(row)]`` is the index of a canonical row object (the coded kernels' input).
ROW_TABLE = np.array(list(BRIDGE_ROWS), dtype=np.int64)
ROW_TABLE.setflags(write=False)
ROW_CODE = {id(r): j for j, r in enumerate(BRIDGE_ROWS)}


@numba.njit(cache=True, fastmath=False)
def integrate_period_coded(y0, sc, tick_ns, dcv, p, k, table):  # pragma: no cover - compiled
    """:func:`integrate_period` with the schedule coded in one int64 array ``sc`` (2 nfti,):
    ``sc[:nfti]`` the FTI starts (ns), ``sc[nfti:]`` row indices into ``table`` (ROW_TABLE).

    Same operations in the same order, so bit-identical to :func:`integrate_period`.
    """
    y = y0.copy()
    m = np.empty(_NM)
    _mech_constants(p, k, m)
    va = np.empty(4)
    nfti = sc.shape[0] // 2
    for j in range(nfti):
        end = sc[j + 1] if j + 1 < nfti else tick_ns
        dt = (end - sc[j]) * _NS
        row = sc[nfti + j]
        for i in range(4):
            va[i] = table[row, i] * dcv
        _rk4(y, va, dt, p, m)
    return y


@numba.njit(cache=True, fastmath=False)
def averaged_period_coded(y0, sc, tick_ns, dcv, p, k, table):  # pragma: no cover - compiled
    """:func:`averaged_period` with the coded schedule of :func:`integrate_period_coded`."""
    y = y0.copy()
    m = np.empty(_NM)
    _mech_constants(p, k, m)
    va = np.empty(4)
    nfti = sc.shape[0] // 2
    for i in range(4):
        on_ns = 0
        for j in range(nfti):
            end = sc[j + 1] if j + 1 < nfti else tick_ns
            on_ns += table[sc[nfti + j], i] * (end - sc[j])
        va[i] = float(on_ns) * dcv / tick_ns
    _rk4(y, va, tick_ns * _NS, p, m)
    return y


def schedule_arrays(schedule: PwmSchedule) -> tuple[np.ndarray, np.ndarray]:
    """(starts_ns int64 (nfti,), states int64 (nfti, 4)) of a schedule, for the kernels."""
    starts = np.array(schedule.starts_ns, dtype=np.int64)
    states = np.array(schedule.states, dtype=np.int64).reshape(len(schedule.starts_ns), 4)
    return starts, states


def integrate_schedule_fast(
    y: np.ndarray, schedule: PwmSchedule, dcv: float, tick_ns: int, arr: ActuatorArrays, k: np.ndarray
) -> np.ndarray:
    """Compiled :func:`scara_plant.model.integrate_schedule` (same arguments, same result to rounding)."""
    starts, states = schedule_arrays(schedule)
    return integrate_period(np.asarray(y, dtype=float), starts, states, int(tick_ns), float(dcv), arr.packed,
                            np.asarray(k, dtype=float))


def integrate_averaged_fast(
    y: np.ndarray, schedule: PwmSchedule, dcv: float, tick_ns: int, arr: ActuatorArrays, k: np.ndarray
) -> np.ndarray:
    """Compiled :func:`scara_plant.model.integrate_averaged`."""
    starts, states = schedule_arrays(schedule)
    return averaged_period(np.asarray(y, dtype=float), starts, states, int(tick_ns), float(dcv), arr.packed,
                           np.asarray(k, dtype=float))
