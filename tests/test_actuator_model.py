"""Actuator relations (Eqs. 11-13), the integrated model F(Y, V_a) (Eq. 22), RK4, numba twin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scara_common.params import load_robot
from scara_common.records import PwmSchedule
from scara_plant import dynamics, kernel, model
from scara_plant.actuator import ActuatorArrays, effective_inertia, link_torque, motor_torque, t_d
from scara_plant.plant import Plant

TICK_NS = 200_000
DCV = 60.0


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _equal_constants(params):
    """Copy of ``params`` with K_b := K_t (SI). The catalogue values (Table 3) differ by ~0.2 %
    (e.g. A: K_t = 0.11866 N m/A, K_b = 0.11841 V s/rad), which makes the electromechanical
    conversion K_t I w != K_b w I not lossless; the energy balance is exact only with K_b = K_t."""
    motors = tuple(dataclasses.replace(m, kb_V_s_per_rad=m.kt_Nm_per_A) for m in params.motors)
    return dataclasses.replace(params, motors=motors)


def _pwm_schedule(tick: int, duty: np.ndarray) -> PwmSchedule:
    """Test-local PWM-like schedule: per motor two centred pulses of width |d| * 100 us on a
    50 ns grid (carrier 100 us), sign(d) selects +-DCV; FTIs are the union of all edges."""
    edges = {0}
    pulses = []
    for i in range(4):
        w = round(abs(duty[i]) * 100_000 / 100) * 100 // 2
        sgn = int(np.sign(duty[i]))
        p = []
        for c in range(2):
            if w > 0 and sgn != 0:
                on, off = c * 100_000 + 50_000 - w, c * 100_000 + 50_000 + w
                p.append((on, off))
                edges.update((on, off))
        pulses.append((sgn, p))
    starts = sorted(e for e in edges if e < TICK_NS)
    states = []
    for s in starts:
        row = []
        for sgn, p in pulses:
            row.append(sgn if any(on <= s < off for on, off in p) else 0)
        states.append(tuple(row))
    return PwmSchedule(tick, tuple(starts), tuple(states), tuple(float(d) for d in duty))


def _random_state(rng, params, arr):
    lo = np.array([j.lower for j in params.joints])
    hi = np.array([j.upper for j in params.joints])
    q = rng.uniform(lo, hi)
    return np.concatenate([rng.normal(0.0, 5.0, 4), arr.n * q, rng.normal(0.0, 150.0, 4)]) * np.r_[
        np.ones(8), arr.free
    ]


def _random_schedule(rng, tick=0):
    nfti = int(rng.integers(1, 18))
    starts = np.sort(rng.choice(np.arange(1, TICK_NS // 50), nfti - 1, replace=False)) * 50
    starts = (0, *(int(s) for s in starts))
    states = tuple(tuple(int(v) for v in rng.integers(-1, 2, 4)) for _ in range(nfti))
    return PwmSchedule(tick, starts, states, (0.0, 0.0, 0.0, 0.0))


# --------------------------------------------------------------------------- actuator relations


def test_lumped_friction_is_motor_plus_gear_plus_referred_joint_friction(params):
    arr = ActuatorArrays.from_params(params)
    for i, m in enumerate(params.motors):
        eta = m.efficiency
        gear = (1.0 - eta) * m.rated_torque_Nm / m.rated_speed_rad_s
        expect = m.viscous_friction_Nms + gear + params.joint_friction[i] / m.gear_ratio**2
        assert arr.fm[i] == pytest.approx(expect, rel=1e-14)
    assert np.all(arr.free == 1.0)
    assert ActuatorArrays.from_params(params, (2, 0)).locked_axes == (0, 2)
    with pytest.raises(ValueError):
        ActuatorArrays.from_params(params, (4,))


def test_effective_inertia_and_td_by_hand(params):
    arr = ActuatorArrays.from_params(params)
    k = dynamics.constants(params, 1.5)
    q = np.array([0.3, -1.1, 0.07, 2.0])
    qd = np.array([1.2, -0.7, 0.3, 4.0])
    de = effective_inertia(arr, q, k)
    n = arr.n
    alpha, beta, delta, i4, m_tip, g = k
    c2 = math.cos(q[1])
    assert de[0, 0] == pytest.approx(arr.jm[0] + (alpha + 2 * beta * c2) / n[0] ** 2, rel=1e-14)
    assert de[0, 1] == pytest.approx((delta + beta * c2) / (n[0] * n[1]), rel=1e-14)
    assert de[2, 2] == pytest.approx(arr.jm[2] + m_tip / n[2] ** 2, rel=1e-14)
    assert de[3, 3] == pytest.approx(arr.jm[3] + i4 / n[3] ** 2, rel=1e-14)
    assert de[1, 3] == pytest.approx(i4 / (n[1] * n[3]), rel=1e-14)
    assert de[0, 2] == 0.0 and de[2, 3] == 0.0
    np.testing.assert_array_equal(de, de.T)
    assert np.all(np.linalg.eigvalsh(de) > 0)
    s2 = math.sin(q[1])
    td = t_d(arr, q, qd, k)
    assert td[0] == pytest.approx(-beta * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2) / n[0], rel=1e-14)
    assert td[1] == pytest.approx(beta * s2 * qd[0] ** 2 / n[1], rel=1e-14)
    assert td[2] == pytest.approx(-m_tip * g / n[2], rel=1e-14)
    assert td[3] == 0.0


def test_motor_torque_of_model_acceleration_is_kt_i(params):
    """Eq. (12) evaluated at the acceleration of Eq. (22) gives back K_t I (Eq. 14), and the link
    torque closes Eq. (11): K_t I = J_m thm_dd + (f_m + b_gear) thm_d + tau_link / n."""
    rng = np.random.default_rng(7)
    arr = ActuatorArrays.from_params(params)
    motor_only = params.motor_array("viscous_friction_Nms") + params.motor_array("gear_loss_Nms")
    for _ in range(20):
        k = dynamics.constants(params, rng.uniform(0, 4))
        y = _random_state(rng, params, arr)
        dy = model.derivative(y, rng.normal(0, 30, 4), arr, k)
        q, qd, qdd = y[4:8] / arr.n, y[8:12] / arr.n, dy[8:12] / arr.n
        kti = arr.kt * y[0:4]
        np.testing.assert_allclose(motor_torque(arr, q, qd, qdd, k), kti, rtol=1e-9, atol=1e-12)
        eq11 = arr.jm * dy[8:12] + motor_only * y[8:12] + link_torque(arr, q, qd, qdd, k) / arr.n
        np.testing.assert_allclose(eq11, kti, rtol=1e-9, atol=1e-12)


def test_derivative_electrical_part_by_hand(params):
    arr = ActuatorArrays.from_params(params)
    k = dynamics.constants(params)
    y = np.r_[[1.0, -2.0, 0.5, 3.0], [0.0, 0.0, 10.0, 0.0], [100.0, -50.0, 20.0, 300.0]]
    va = np.array([12.0, -6.0, 0.0, 60.0])
    dy = model.derivative(y, va, arr, k)
    for i, m in enumerate(params.motors):
        expect = (va[i] - m.kb_V_s_per_rad * y[8 + i] - m.resistance_ohm * y[i]) / m.inductance_H
        assert dy[i] == pytest.approx(expect, rel=1e-14)
    np.testing.assert_array_equal(dy[4:8], y[8:12])


def test_locked_axes_remove_rows_of_the_mechanics(params):
    rng = np.random.default_rng(3)
    arr_all = ActuatorArrays.from_params(params)
    for locked in [(0,), (1, 3), (2,), (0, 1, 2, 3)]:
        arr = ActuatorArrays.from_params(params, locked)
        k = dynamics.constants(params, 2.0)
        y = _random_state(rng, params, arr)
        va = rng.normal(0, 30, 4)
        dy = model.derivative(y, va, arr, k)
        lk = np.array(locked)
        free = np.setdiff1d(np.arange(4), lk)
        np.testing.assert_array_equal(dy[4 + lk], 0.0)
        np.testing.assert_array_equal(dy[8 + lk], 0.0)
        # electrical part: zero back emf on locked axes
        expect_di = (va - arr.kb * y[8:12] - arr.r * y[0:4]) / arr.l
        np.testing.assert_allclose(dy[:4], expect_di, rtol=1e-14)
        if free.size:
            # independent: the reduced system of the free axes, solved on its own
            q, qd = y[4:8] / arr.n, y[8:12] / arr.n
            de = effective_inertia(arr_all, q, k)
            rhs = arr.kt * y[0:4] - arr.fm * y[8:12] - t_d(arr_all, q, qd, k)
            expect = np.linalg.solve(de[np.ix_(free, free)], rhs[free])
            np.testing.assert_allclose(dy[8 + free], expect, rtol=1e-12)


# --------------------------------------------------------------------------- energy balance


def _power_augmented(y_aug, va, arr, k):
    """d/dt of [Y (12), E_in, E_copper, E_friction, int (K_t - K_b) I w dt] (J)."""
    y = y_aug[:12]
    i_a, w = y[0:4], y[8:12]
    dy = model.derivative(y, va, arr, k)
    return np.concatenate(
        [dy, [va @ i_a, np.sum(arr.r * i_a**2), np.sum(arr.fm * w**2), np.sum((arr.kt - arr.kb) * i_a * w)]]
    )


def _rk4_aug(y, va, dt, arr, k):
    k1 = _power_augmented(y, va, arr, k)
    k2 = _power_augmented(y + 0.5 * dt * k1, va, arr, k)
    k3 = _power_augmented(y + 0.5 * dt * k2, va, arr, k)
    k4 = _power_augmented(y + dt * k3, va, arr, k)
    return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _stored_energy(y, arr, k):
    """Kinetic 1/2 w^T D_e w + potential -M g d3 + magnetic 1/2 L I^2 (J)."""
    q = y[4:8] / arr.n
    w = y[8:12]
    kinetic = 0.5 * w @ effective_inertia(arr, q, k) @ w
    potential = -k[4] * k[5] * q[2]
    magnetic = 0.5 * np.sum(arr.l * y[0:4] ** 2)
    return kinetic + potential + magnetic


def _run_energy(params, payload, n_ticks=250, sub=2):
    """50 ms of PWM-like switched voltages (slowly varying duties) plus 2 ms at constant voltage.

    Each FTI is integrated by ``sub`` RK4 steps of the augmented system (state and power integrals).
    """
    arr = ActuatorArrays.from_params(params)
    k = dynamics.constants(params, payload)
    y = np.zeros(16)
    y[4:8] = arr.n * np.array([0.2, -0.5, 0.05, 1.0])
    e0 = _stored_energy(y[:12], arr, k)
    phase = np.array([0.0, 1.0, 2.0, 3.0])
    for tick in range(n_ticks):
        duty = 0.45 * np.sin(2 * np.pi * 40.0 * tick * TICK_NS * 1e-9 + phase)
        sched = _pwm_schedule(tick, duty)
        # the Y part alone must follow model.integrate_schedule (same RK4, same FTIs)
        y_model = model.integrate_schedule(y[:12], sched, DCV, TICK_NS, arr, k) if tick < 3 else None
        for dur, st in zip(model.fti_durations_ns(sched, TICK_NS), sched.states, strict=True):
            va = np.array(st, float) * DCV
            if sub == 1:
                y = _rk4_aug(y, va, dur * 1e-9, arr, k)
            else:
                for _ in range(sub):
                    y = _rk4_aug(y, va, dur * 1e-9 / sub, arr, k)
        if y_model is not None and sub == 1:
            np.testing.assert_allclose(y[:12], y_model, rtol=1e-13, atol=1e-13)
    for _ in range(40):  # constant voltages
        y = _rk4_aug(y, np.array([20.0, -15.0, 30.0, 10.0]), 50e-6, arr, k)
    e_in, e_cu, e_fr, e_conv = y[12:16]
    e_out = _stored_energy(y[:12], arr, k) - e0 + e_cu + e_fr
    return e_in, e_out, e_conv, y


def test_energy_balance_with_equal_motor_constants(params):
    p = _equal_constants(params)
    e_in, e_out, e_conv, y = _run_energy(p, payload=2.5)
    assert np.max(np.abs(y[8:12])) > 50.0  # the motors really moved
    assert e_conv == 0.0
    assert abs(e_out - e_in) < 1e-6 * abs(e_in)


def test_energy_imbalance_with_catalogue_constants_is_kt_minus_kb_power(params):
    e_in, e_out, e_conv, _ = _run_energy(params, payload=0.0)
    assert abs(e_conv) > 50e-6 * abs(e_in)  # the 0.2 % mismatch is far above the tolerance ...
    # ... and it is exactly the electromechanical conversion imbalance int (K_t - K_b) I w dt
    assert abs((e_out - e_in) - e_conv) < 1e-6 * abs(e_in)


def test_rk4_step_is_the_model_integration_per_fti(params):
    """One RK4 step of the augmented system per FTI reproduces model.integrate_schedule."""
    _run_energy(params, payload=1.0, n_ticks=3, sub=1)


# --------------------------------------------------------------------------- RK4 order


def test_rk4_converges_at_fourth_order(params):
    arr = ActuatorArrays.from_params(params)
    k = dynamics.constants(params, 3.0)
    y0 = np.r_[[5.0, -3.0, 4.0, 2.0], arr.n * np.array([0.4, 1.2, 0.05, -0.5]), [200.0, -150.0, 100.0, 300.0]]
    va = np.array([30.0, -20.0, 25.0, 15.0])
    horizon = 1e-3

    def run(nsteps):
        y = y0.copy()
        for _ in range(nsteps):
            y = model.rk4_step(y, va, horizon / nsteps, arr, k)
        return y

    ref = run(640)
    scale = np.r_[np.full(4, np.abs(ref[0:4]).max()), np.full(4, np.abs(ref[4:8]).max()),
                  np.full(4, np.abs(ref[8:12]).max())]
    errs = [np.max(np.abs(run(n) - ref) / scale) for n in (10, 20, 40)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(13.0 < r < 19.0 for r in ratios), (errs, ratios)


# --------------------------------------------------------------------------- compiled kernel


def _kernel_period(params, arr, averaged):
    """The plant kernel's advance as a function of (y, schedule, dcv, tick_ns, arr, k), like the model's."""

    def run(y, sched, dcv, tick_ns, arr_, k):
        assert dcv == params.drive.bus_voltage_V and tick_ns == TICK_NS and arr_ is arr
        pa = kernel.make_params(params, arr, averaged=averaged)
        sa = kernel.new_state(pa, y, k, 0.0)
        starts, codes = Plant._coded(sched)
        assert kernel.advance(pa, sa, len(starts), starts, codes) == kernel.OK
        return sa[0]["y"].copy()

    return run


@pytest.mark.parametrize("locked", [(), (1,), (0, 3), (2,), (0, 1, 2, 3)])
def test_fast_matches_reference(params, locked):
    rng = np.random.default_rng(11 + len(locked) + sum(locked))
    arr = ActuatorArrays.from_params(params, locked)
    for _ in range(12):
        k = dynamics.constants(params, rng.uniform(0.0, params.max_payload_kg))
        y = _random_state(rng, params, arr)
        sched = _random_schedule(rng)
        scale = np.repeat([np.abs(y[b:b + 4]).max() + 1.0 for b in (0, 4, 8)], 4)
        for ref_fn, fast_fn in (
            (model.integrate_schedule, _kernel_period(params, arr, averaged=False)),
            (model.integrate_averaged, _kernel_period(params, arr, averaged=True)),
        ):
            ref = ref_fn(y, sched, DCV, TICK_NS, arr, k)
            got = fast_fn(y, sched, DCV, TICK_NS, arr, k)
            assert np.all(np.abs(got - ref) <= 1e-12 * np.maximum(np.abs(ref), scale)), (got - ref)
            assert np.any(ref != y)


def test_averaged_voltage_is_on_time_weighted_mean():
    sched = PwmSchedule(0, (0, 50_000, 150_000), ((1, 0, -1, 1), (0, 1, -1, -1), (1, 0, 0, 1)), (0, 0, 0, 0))
    v = model.averaged_voltage(sched, DCV, TICK_NS)
    # per motor: on-time (ns) of +DCV minus -DCV, over 200 us
    np.testing.assert_allclose(v, DCV * np.array([100e3, 100e3, -150e3, 0.0]) / 200e3, rtol=1e-15)


def test_single_fti_switched_equals_averaged(params):
    arr = ActuatorArrays.from_params(params)
    k = dynamics.constants(params)
    y = np.r_[np.zeros(4), arr.n * np.array([0.1, 0.2, 0.01, 0.3]), np.zeros(4)]
    sched = PwmSchedule(0, (0,), ((1, -1, 0, 1),), (1.0, -1.0, 0.0, 1.0))
    switched = model.integrate_schedule(y, sched, DCV, TICK_NS, arr, k)
    np.testing.assert_array_equal(switched, model.integrate_averaged(y, sched, DCV, TICK_NS, arr, k))
