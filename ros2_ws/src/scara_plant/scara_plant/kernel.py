"""The plant's step, once: sense, advance over the fine time intervals, joint sample (compiled).

Same maths as the numpy reference :mod:`scara_plant.model` (Eq. 22, classical RK4 per fine time
interval, V_a constant over each), written as scalar code; the reference stays as the oracle the
tests hold this kernel to (1e-12). The 4x4 solve of Eq. (20) exploits the structure of D_e: Z
(index 2) is decoupled (D_e,3j = 0 for j != 3), the remaining A, B, W block is a symmetric
positive definite 3x3 solved by an explicit LDL^T factorisation. A locked axis gets an identity
row/column and a zero right-hand side, exactly as in the reference.

Records: :data:`PARAMS` (actuator constants of :class:`scara_plant.actuator.ActuatorArrays`,
converters, mode), :data:`STATE` (Y, the payload's dynamic constants ``k`` of
:func:`scara_plant.dynamics.constants` and the derived :data:`MECH` constants, the tick, the
power-stage flag). Kernels: :func:`sense` (encoder counts and current A/D codes of Y(t_k)),
:func:`advance` (Y(t_k) -> Y(t_k+1) over a coded PWM schedule), :func:`joint_sample` (the SI
link and motor side of Y(t_k)), :func:`set_constants` (a new payload), :func:`derivative`.
All compiled with ``cache=True`` (needs a writable NUMBA_CACHE_DIR or package directory).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scara_common.converters import clamp_code, rha
from scara_common.params import RobotParams
from scara_common.records import BRIDGE_ROWS
from scara_common.timebase import TICK_NS

from scara_plant.actuator import ActuatorArrays
from scara_plant.dynamics import N_DYN_CONSTANTS, inverse_dynamics_terms

__all__ = ["PARAMS", "STATE", "MECH", "ROW_TABLE", "make_params", "new_state", "sense", "advance", "joint_sample",
           "set_constants", "derivative", "OK", "NON_FINITE", "JS_FIELDS"]

_NS = 1e-9
OK, NON_FINITE = 0, 1
#: Eq. (7) written out, the very source scara_plant.dynamics.inverse_dynamics evaluates, compiled
_inverse_dynamics = numba.njit(cache=True)(inverse_dynamics_terms)
#: rows of the :func:`joint_sample` output (4 axes each)
JS_FIELDS = ("q", "qd", "qdd", "theta_m", "omega_m", "tau_m", "tau_link")

#: the bridge-state row of each row code (scara_common.records.BRIDGE_ROWS), (81, 4) int64
ROW_TABLE = np.array(BRIDGE_ROWS, dtype=np.int64)
ROW_TABLE.setflags(write=False)

PARAMS = np.dtype([
    ("n", "f8", (4,)),          # gear ratio theta_m / q (rad/rad; Z rad/m)
    ("jm", "f8", (4,)),         # motor inertia J_m (kg m^2)
    ("fm", "f8", (4,)),         # lumped viscous loss at the motor F_m (N m s/rad)
    ("kt", "f8", (4,)),         # torque constant K_t (N m/A)
    ("kb", "f8", (4,)),         # back-emf constant K_b (V s/rad)
    ("r", "f8", (4,)),          # armature resistance R_a (ohm)
    ("l", "f8", (4,)),          # armature inductance L_a (H)
    ("b_joint", "f8", (4,)),    # link-side viscous friction (N m s/rad; Z N s/m)
    ("free", "f8", (4,)),       # 1 moving axis, 0 locked
    ("dcv", "f8"),              # bus voltage (V)
    ("tick_ns", "i8"),          # the period one advance integrates (ns)
    ("cpr", "f8", (4,)),        # encoder counts per motor revolution
    ("adc_half", "i8"), ("adc_fs", "f8", (4,)),   # current A/D: 2^(bits-1), full scale (A)
    ("averaged", "i8"),         # 1: one RK4 step per period at the mean voltage; 0: one per FTI
], align=True)

#: constants of D_e and T_d for one payload and locking (:func:`set_constants`). D_e of the A, B, W
#: block (indices 0, 1, 3) with c2 = cos(q_B) is [[a, b, c], [b, d, e], [c, e, f]]:
#: a = a0 + a1 c2, b = b0 + b1 c2; Z (decoupled): zz. H_A = -beta s2 (2 qd_A qd_B + qd_B^2),
#: H_B = beta s2 qd_A^2; gz = G_Z / n_Z (N m at the motor).
MECH = np.dtype([
    ("a0", "f8"), ("a1", "f8"), ("b0", "f8"), ("b1", "f8"), ("c", "f8"), ("d", "f8"), ("e", "f8"), ("f", "f8"),
    ("zz", "f8"), ("inv_n0", "f8"), ("inv_n1", "f8"), ("beta", "f8"), ("gz", "f8"),
], align=True)

STATE = np.dtype([
    ("tick", "i8"),                       # the state is Y(t_tick)
    ("y", "f8", (12,)),                   # [I_a (A), theta_m (rad), thetadot_m (rad/s)]
    ("k", "f8", (N_DYN_CONSTANTS,)),      # dynamic constants of the payload in force
    ("payload_kg", "f8"),
    ("mech", MECH),
    ("off", "i8"),                        # 1: power stage off (every bridge freewheels)
    ("va", "f8", (4,)),                   # scratch
], align=True)


def make_params(params: RobotParams, arr: ActuatorArrays, *, averaged: bool) -> np.ndarray:
    """The :data:`PARAMS` record (shape (1,)) of a robot with its actuator arrays (locking included)."""
    rec = np.zeros(1, PARAMS)
    p = rec[0]
    for name in ("n", "jm", "fm", "kt", "kb", "r", "l", "b_joint", "free"):
        p[name] = getattr(arr, name)
    p["dcv"] = params.drive.bus_voltage_V
    p["tick_ns"] = TICK_NS
    p["cpr"] = [float(m.counts_per_rev) for m in params.motors]
    p["adc_half"] = 1 << (params.drive.current_adc_bits - 1)
    p["adc_fs"] = params.drive.current_adc_full_scale_A
    p["averaged"] = bool(averaged)
    return rec


def new_state(pa: np.ndarray, y0: np.ndarray, k: np.ndarray, payload_kg: float) -> np.ndarray:
    """The :data:`STATE` record (shape (1,)) at tick 0 with Y = ``y0`` and the constants ``k``."""
    rec = np.zeros(1, STATE)
    rec[0]["y"] = y0
    set_constants(pa, rec, np.asarray(k, float), float(payload_kg))
    return rec


@numba.njit(cache=True)
def set_constants(pa, sa, k, payload_kg):  # pragma: no cover - compiled
    """The payload ``payload_kg`` with its dynamic constants ``k`` from now on (the :data:`MECH` part)."""
    p = pa[0]
    s = sa[0]
    for j in range(k.shape[0]):
        s.k[j] = k[j]
    s.payload_kg = payload_kg
    _mech(p, k, s.mech)


@numba.njit(cache=True)
def _mech(p, k, m):  # pragma: no cover - compiled
    n0, n1, n2, n3 = p.n[0], p.n[1], p.n[2], p.n[3]
    f0, f1, f2, f3 = p.free[0], p.free[1], p.free[2], p.free[3]
    i4 = k[3]
    m.a0 = (p.jm[0] + k[0] / (n0 * n0)) * f0 + (1.0 - f0)
    m.a1 = 2.0 * k[1] / (n0 * n0) * f0
    m.b0 = k[2] / (n0 * n1) * f0 * f1
    m.b1 = k[1] / (n0 * n1) * f0 * f1
    m.c = i4 / (n0 * n3) * f0 * f3
    m.d = (p.jm[1] + k[2] / (n1 * n1)) * f1 + (1.0 - f1)
    m.e = i4 / (n1 * n3) * f1 * f3
    m.f = (p.jm[3] + i4 / (n3 * n3)) * f3 + (1.0 - f3)
    m.zz = (p.jm[2] + k[4] / (n2 * n2)) * f2 + (1.0 - f2)
    m.inv_n0 = 1.0 / n0
    m.inv_n1 = 1.0 / n1
    m.beta = k[1]
    m.gz = -k[4] * k[5] / n2


@numba.njit(inline="always")
def _rhs(y0, y1, y2, y3, y5, y8, y9, y10, y11, va, p, m):  # pragma: no cover - compiled
    """dY/dt of Eq. (22) from the scalars of Y it depends on; returns the 12 derivatives.

    Scalar form (inlined into its callers, so the state stays in registers).
    """
    w0 = y8 * p.free[0]
    w1 = y9 * p.free[1]
    w2 = y10 * p.free[2]
    w3 = y11 * p.free[3]
    # electrical part, Eq. (18)
    e0 = (va[0] - p.kb[0] * w0 - p.r[0] * y0) / p.l[0]
    e1 = (va[1] - p.kb[1] * w1 - p.r[1] * y1) / p.l[1]
    e2 = (va[2] - p.kb[2] * w2 - p.r[2] * y2) / p.l[2]
    e3 = (va[3] - p.kb[3] * w3 - p.r[3] * y3) / p.l[3]
    # link side: q_B = theta_mB / n_B enters D and H; qd = w / n
    q1 = y5 * m.inv_n1
    qd0 = w0 * m.inv_n0
    qd1 = w1 * m.inv_n1
    c2 = math.cos(q1)
    hs = m.beta * math.sin(q1)
    # right-hand side K_t I - F_m w - T_d (zero on locked axes)
    r0 = (p.kt[0] * y0 - p.fm[0] * w0 + hs * (2.0 * qd0 * qd1 + qd1 * qd1) * m.inv_n0) * p.free[0]
    r1 = (p.kt[1] * y1 - p.fm[1] * w1 - hs * qd0 * qd0 * m.inv_n1) * p.free[1]
    r2 = (p.kt[2] * y2 - p.fm[2] * w2 - m.gz) * p.free[2]
    r3 = (p.kt[3] * y3 - p.fm[3] * w3) * p.free[3]
    # LDL^T of the A, B, W block [[a, b, c], [b, d, e], [c, e, f]]; Z is decoupled
    a = m.a0 + m.a1 * c2
    b = m.b0 + m.b1 * c2
    c = m.c
    l21 = b / a
    l31 = c / a
    dd2 = m.d - l21 * b
    l32 = (m.e - l31 * b) / dd2
    dd3 = m.f - l31 * c - l32 * l32 * dd2
    z2 = r1 - l21 * r0
    z3 = r3 - l31 * r0 - l32 * z2
    x3 = z3 / dd3
    x2 = z2 / dd2 - l32 * x3
    return e0, e1, e2, e3, w0, w1, w2, w3, r0 / a - l21 * x2 - l31 * x3, x2, r2 / m.zz, x3


@numba.njit(cache=True)
def derivative(pa, sa, va, out):  # pragma: no cover - compiled
    """dY/dt of Eq. (22) at the state's Y for armature voltages ``va`` (4,) V, into ``out`` (12,)."""
    p = pa[0]
    s = sa[0]
    y = s.y
    d = _rhs(y[0], y[1], y[2], y[3], y[5], y[8], y[9], y[10], y[11], va, p, s.mech)
    for i in range(12):
        out[i] = d[i]


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def sense(pa, sa, counts, codes):  # pragma: no cover - compiled
    """Encoder counts floor(theta_m CPR / 2 pi) and current A/D codes
    clamp(round_half_away(I / I_fs 2^(bits-1))) of Y(t_tick), into ``counts``/``codes`` (4,) int64."""
    p = pa[0]
    y = sa[0].y
    two_pi = 2.0 * math.pi
    for i in range(4):
        counts[i] = math.floor(y[4 + i] * p.cpr[i] / two_pi)
        codes[i] = clamp_code(rha(y[i] / p.adc_fs[i] * p.adc_half), p.adc_half)


@numba.njit(cache=True)
def advance(pa, sa, nfti, starts, codes):  # pragma: no cover - compiled
    """Y(t_k) -> Y(t_k+1) over the schedule (``nfti`` intervals, ``starts`` ns from the tick, row
    ``codes`` of ROW_TABLE, 0..80 as the servo kernel and scara_record.fastcdr.parse_pwm give them):
    one RK4 step per interval with V_a = row * DCV (switched), or one step
    over the period at the mean applied voltage (averaged; integer-exact weighting). With the power
    stage off the schedule is ignored (every bridge freewheels, V_a = 0). Returns OK or NON_FINITE
    (the state is then left as it became)."""
    p = pa[0]
    s = sa[0]
    y = s.y
    va = s.va
    tick_ns = p.tick_ns
    if s.off != 0:
        for i in range(4):
            va[i] = 0.0 * p.dcv
        _rk4(y, va, tick_ns * _NS, p, s.mech)
    elif p.averaged == 0:
        for j in range(nfti):
            stop = starts[j + 1] if j + 1 < nfti else tick_ns
            dt = (stop - starts[j]) * _NS
            c = codes[j]
            for i in range(4):
                va[i] = ROW_TABLE[c, i] * p.dcv
            _rk4(y, va, dt, p, s.mech)
    else:
        # the on-time of each bridge state, integer ns (exact, so the order of the sums is free):
        # one pass over the intervals, each row looked up once (no division per axis and interval)
        on0 = on1 = on2 = on3 = 0
        for j in range(nfti):
            stop = starts[j + 1] if j + 1 < nfti else tick_ns
            d = stop - starts[j]
            c = codes[j]
            on0 += ROW_TABLE[c, 0] * d
            on1 += ROW_TABLE[c, 1] * d
            on2 += ROW_TABLE[c, 2] * d
            on3 += ROW_TABLE[c, 3] * d
        va[0] = float(on0) * p.dcv / tick_ns
        va[1] = float(on1) * p.dcv / tick_ns
        va[2] = float(on2) * p.dcv / tick_ns
        va[3] = float(on3) * p.dcv / tick_ns
        _rk4(y, va, tick_ns * _NS, p, s.mech)
    s.tick += 1
    for i in range(12):
        if not (abs(y[i]) < 1e300):
            return NON_FINITE
    return OK


@numba.njit(cache=True)
def joint_sample(pa, sa, out):  # pragma: no cover - compiled
    """The SI state of Y(t_tick) into ``out`` (7, 4), rows :data:`JS_FIELDS`: q (rad; Z m), qd, qdd
    (Eq. 20), theta_m (rad), omega_m (rad/s), tau_m = K_t I_a (N m), tau_link = D qdd + H + G +
    b_joint qd (the transmission's torque on the link, N m; Z N)."""
    p = pa[0]
    s = sa[0]
    y = s.y
    va = s.va
    for i in range(4):
        va[i] = 0.0
    d = _rhs(y[0], y[1], y[2], y[3], y[5], y[8], y[9], y[10], y[11], va, p, s.mech)
    for i in range(4):
        w = y[8 + i] * p.free[i]
        out[0, i] = y[4 + i] / p.n[i]
        out[1, i] = w / p.n[i]
        out[2, i] = d[8 + i] / p.n[i]
        out[3, i] = y[4 + i]
        out[4, i] = w
        out[5, i] = p.kt[i] * y[i]
    tau = _inverse_dynamics(out[0, 1], out[1, 0], out[1, 1], out[2, 0], out[2, 1], out[2, 2], out[2, 3], s.k)
    for i in range(4):
        out[6, i] = tau[i] + p.b_joint[i] * out[1, i]
