"""Plant core: sensing, tick discipline, locked rotor, free-running motor, payload, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scara_common.kinematics import motor_to_counts
from scara_common.params import load_robot
from scara_common.records import PwmSchedule
from scara_plant.plant import Plant

TICK_NS = 200_000
DCV = 60.0


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _const(tick, state, nfti=1):
    """Schedule holding one bridge state for the whole period, split into ``nfti`` equal FTIs."""
    step = TICK_NS // nfti
    return PwmSchedule(tick, tuple(j * step for j in range(nfti)), (tuple(state),) * nfti, tuple(map(float, state)))


def _duty(tick, on_ns, state):
    """Bridge ``state`` during [0, on_ns), freewheel after."""
    return PwmSchedule(tick, (0, on_ns), (tuple(state), (0, 0, 0, 0)), (0.0, 0.0, 0.0, 0.0))


# --------------------------------------------------------------------------- sensing


def test_encoder_counts_floor_including_negative_angles(params):
    plant = Plant(params)
    assert plant.sense(0).counts == (0, 0, 0, 0)
    # CPR: A, B 4 x 1000; Z, W 4 x 500
    plant.set_state(np.r_[np.zeros(4), [0.1, -0.1, 10.0, -1e-9], np.zeros(4)])
    # 0.1 * 4000 / 2pi = 63.66 -> 63; -63.66 -> -64; 10 * 2000 / 2pi = 3183.1 -> 3183; tiny negative -> -1
    s = plant.sense(0)
    assert s.counts == (63, -64, 3183, -1)
    assert all(type(c) is int for c in s.counts)
    # from q0 through the gear ratios: A 0.001 rad * 100, B -0.00125 rad * 80, Z 1 mm * 785.4 rad/m
    s = Plant(params, q0=[0.001, -0.00125, 0.001, 0.0]).sense(0)
    assert s.counts[:3] == (63, -64, math.floor(0.7854 * 2000 / (2 * math.pi)))


def test_encoder_counts_agree_with_kinematics(params):
    rng = np.random.default_rng(2)
    plant = Plant(params)
    for _ in range(200):
        theta = rng.normal(0.0, 10.0 ** rng.uniform(-4, 3), 4)
        plant.set_state(np.r_[np.zeros(4), theta, np.zeros(4)])
        assert plant.sense(0).counts == motor_to_counts(params, theta)


def test_current_adc_rounds_half_away_and_clamps(params):
    plant = Plant(params)
    # full scale A 25 A, B 20 A, 12 bits: code = I / I_fs * 2048
    i_a = 10.5 * 25.0 / 2048.0    # exactly code 10.5 -> 11
    i_b = -3.5 * 20.0 / 2048.0    # exactly -3.5 -> -4
    assert i_a / 25.0 * 2048 == 10.5 and i_b / 20.0 * 2048 == -3.5
    plant.set_state(np.r_[[i_a, i_b, 30.0, -30.0], np.zeros(8)])
    assert plant.sense(0).current_adc == (11, -4, 2047, -2048)
    plant.set_state(np.r_[[-i_a, -i_b, -20.0, 15.0], np.zeros(8)])
    assert plant.sense(0).current_adc == (-11, 4, -2048, 2047)
    plant.set_state(np.r_[[0.2, -0.2, 1e-6, 0.0], np.zeros(8)])
    # 0.2 / 25 * 2048 = 16.384 -> 16; -0.2 / 20 * 2048 = -20.48 -> -20
    assert plant.sense(0).current_adc == (16, -20, 0, 0)
    assert all(type(c) is int for c in plant.sense(0).current_adc)


def test_wrong_tick_and_bad_schedules_raise(params):
    plant = Plant(params)
    with pytest.raises(ValueError):
        plant.advance(1, _const(1, (0, 0, 0, 0)))
    with pytest.raises(ValueError):
        plant.sense(1)
    with pytest.raises(ValueError):
        plant.advance(0, _const(1, (0, 0, 0, 0)))   # schedule of another tick
    bad = [
        PwmSchedule(0, (10,), ((0, 0, 0, 0),), (0, 0, 0, 0)),                        # must start at 0
        PwmSchedule(0, (0, 500, 500), ((0, 0, 0, 0),) * 3, (0, 0, 0, 0)),           # not increasing
        PwmSchedule(0, (0, TICK_NS), ((0, 0, 0, 0),) * 2, (0, 0, 0, 0)),            # beyond the period
        PwmSchedule(0, (0, 500), ((0, 0, 0, 0),), (0, 0, 0, 0)),                    # rows missing
        PwmSchedule(0, (0,), ((0, 2, 0, 0),), (0, 0, 0, 0)),                        # not a bridge state
    ]
    for sched in bad:
        with pytest.raises(ValueError):
            plant.advance(0, sched)
    assert plant.tick == 0
    plant.advance(0, _const(0, (0, 0, 0, 0)))
    assert plant.tick == 1
    plant.sense(1)
    for kwargs in ({"mode": "exact"}, {"implementation": "c"}, {"q0": [0, 0, 0]}, {"payload_kg": 9.0},
                   {"locked_axes": (5,)}):
        with pytest.raises(ValueError):
            Plant(params, **kwargs)


# --------------------------------------------------------------------------- physics


@pytest.mark.parametrize("implementation", ["fast", "reference"])
def test_locked_rotor_current_is_first_order_rl(params, implementation):
    """All axes locked, constant bridge states: I(t) = V/R (1 - exp(-t R/L)) per axis.

    The period is split into 40 FTIs of 5 us (same voltage) so the RK4 truncation error is below
    1e-9 even on W, whose L/R = 0.36 ms is only 1.8 ticks."""
    plant = Plant(params, q0=[0.3, -0.4, 0.02, 1.0], implementation=implementation, locked_axes=(0, 1, 2, 3))
    state = (1, -1, 1, 1)
    v = DCV * np.array(state, float)
    r = params.motor_array("resistance_ohm")
    ll = params.motor_array("inductance_H")
    theta0 = plant.state[4:8]
    for tick in range(25):
        plant.advance(tick, _const(tick, state, nfti=40))
        t = (tick + 1) * TICK_NS * 1e-9
        expect = v / r * (1.0 - np.exp(-t * r / ll))
        np.testing.assert_allclose(plant.state[0:4], expect, rtol=1e-9, atol=0)
        np.testing.assert_array_equal(plant.state[4:8], theta0)
        np.testing.assert_array_equal(plant.state[8:12], 0.0)
    js = plant.joint_state()
    np.testing.assert_array_equal(js.omega_m, 0.0)
    np.testing.assert_allclose(js.tau_m, params.motor_array("kt_Nm_per_A") * expect, rtol=1e-9)


@pytest.mark.parametrize(
    ("axis", "mode", "on_ns", "ticks"), [(3, "switched", TICK_NS, 1000), (0, "averaged", 80_000, 1500)]
)
def test_free_motor_settles_at_dc_motor_steady_state(params, axis, mode, on_ns, ticks):
    """One axis free (no gravity on A or W), the others locked: K_b w = V - R I and K_t I = F_m w."""
    locked = tuple(i for i in range(4) if i != axis)
    plant = Plant(params, q0=[0.2, 0.5, 0.0, 0.0], mode=mode, locked_axes=locked)
    state = tuple(1 if i == axis else 0 for i in range(4))
    for tick in range(ticks):
        plant.advance(tick, _duty(tick, on_ns, state) if on_ns < TICK_NS else _const(tick, state))
    m = params.motors[axis]
    fm = plant.actuator.fm[axis]
    v = DCV * on_ns / TICK_NS
    i_a = plant.state[axis]
    w = plant.state[8 + axis]
    assert abs(m.kb_V_s_per_rad * w - (v - m.resistance_ohm * i_a)) < 1e-6 * v
    assert abs(m.kt_Nm_per_A * i_a - fm * w) < 1e-6 * m.kt_Nm_per_A * i_a
    w_ss = v * m.kt_Nm_per_A / (m.kt_Nm_per_A * m.kb_V_s_per_rad + m.resistance_ohm * fm)
    assert w == pytest.approx(w_ss, rel=1e-6)
    np.testing.assert_array_equal(plant.state[8:12][list(locked)], 0.0)


def test_joint_state_of_falling_z_axis_by_hand(params):
    """At rest with zero current, Z accelerates down under M g held only by the motor inertia:
    (J_m n^2 + M) qdd = M g, and the transmission force is tau = -n^2 J_m qdd (Eq. 11 with I = 0)."""
    plant = Plant(params, q0=[0.0, 0.0, 0.05, 0.0], payload_kg=2.0)
    js = plant.joint_state()
    mz = params.motors[2]
    m_tip = params.links[2].mass_kg + params.links[3].mass_kg + 2.0
    qdd = m_tip * params.gravity_m_s2 / (mz.inertia_kgm2 * mz.gear_ratio**2 + m_tip)
    assert js.tau_link[2] == pytest.approx(-(mz.gear_ratio**2) * mz.inertia_kgm2 * qdd, rel=1e-12)
    np.testing.assert_allclose(js.tau_link[[0, 1, 3]], 0.0, atol=1e-15)
    assert js.q[2] == pytest.approx(0.05, rel=1e-15) and js.tick == 0
    np.testing.assert_array_equal(js.i_A, 0.0)
    # after a while it moves down (positive d3) and the encoder follows
    for tick in range(50):
        plant.advance(tick, _const(tick, (0, 0, 0, 0)))
    js = plant.joint_state()
    assert js.qd[2] > 0 and js.q[2] > 0.05 and js.tick == 50
    assert js.omega_m[2] == pytest.approx(mz.gear_ratio * js.qd[2], rel=1e-15)


def test_set_payload_takes_effect_at_next_advance(params):
    sched = [_duty(t, 60_000, (1, -1, 1, 1)) for t in range(10)]
    a = Plant(params, q0=[0.1, 0.2, 0.03, 0.0])
    for t in range(5):
        a.advance(t, sched[t])
    b = Plant(params, q0=[0.1, 0.2, 0.03, 0.0], payload_kg=4.0)
    b.set_state(a.state)
    b.tick = 5
    c = Plant(params, q0=[0.1, 0.2, 0.03, 0.0])
    c.set_state(a.state)
    c.tick = 5
    a.set_payload(4.0)
    assert a.payload_kg == 4.0
    for t in range(5, 10):
        a.advance(t, sched[t])
        b.advance(t, sched[t])
        c.advance(t, sched[t])
    np.testing.assert_array_equal(a.state, b.state)
    assert not np.array_equal(a.state, c.state)
    with pytest.raises(ValueError):
        a.set_payload(-1.0)


def test_reset_and_determinism_and_fast_equals_reference(params):
    rng = np.random.default_rng(5)
    scheds = []
    for t in range(30):
        duty = rng.uniform(-1, 1, 4)
        on = int(rng.integers(1, TICK_NS // 50)) * 50
        scheds.append(PwmSchedule(t, (0, on), (tuple(int(np.sign(d)) for d in duty), (0, 0, 0, 0)), tuple(duty)))

    def run(plant):
        out = []
        for s in scheds:
            out.append((plant.sense(s.tick), plant.state))
            plant.advance(s.tick, s)
        return out, plant.state

    for locked in ((), (1,)):
        for mode in ("switched", "averaged"):
            p1 = Plant(params, q0=[0.5, -0.3, 0.1, 2.0], payload_kg=1.0, mode=mode, locked_axes=locked)
            first = run(p1)
            p1.reset()
            assert p1.tick == 0
            again = run(p1)
            fresh = run(Plant(params, q0=[0.5, -0.3, 0.1, 2.0], payload_kg=1.0, mode=mode, locked_axes=locked))
            np.testing.assert_array_equal(first[1], again[1])
            np.testing.assert_array_equal(first[1], fresh[1])
            assert [s for s, _ in first[0]] == [s for s, _ in fresh[0]]
            ref = run(Plant(params, q0=[0.5, -0.3, 0.1, 2.0], payload_kg=1.0, mode=mode, locked_axes=locked,
                            implementation="reference"))
            scale = np.repeat([np.abs(ref[1][b:b + 4]).max() + 1.0 for b in (0, 4, 8)], 4)
            assert np.all(np.abs(first[1] - ref[1]) <= 1e-11 * scale)
            if locked:
                np.testing.assert_array_equal(first[1][[5, 9]], [p1.actuator.n[1] * -0.3, 0.0])


def test_joint_state_fast_equals_reference(params):
    rng = np.random.default_rng(9)
    for locked in ((), (2,)):
        pf = Plant(params, payload_kg=3.0, locked_axes=locked)
        pr = Plant(params, payload_kg=3.0, locked_axes=locked, implementation="reference")
        for _ in range(10):
            y = np.r_[rng.normal(0, 5, 4), rng.normal(0, 30, 4), rng.normal(0, 200, 4)]
            pf.set_state(y)
            pr.set_state(y)
            jf, jr = pf.joint_state(), pr.joint_state()
            for name in ("q", "qd", "theta_m", "omega_m", "tau_m", "i_A"):
                np.testing.assert_array_equal(getattr(jf, name), getattr(jr, name))
            np.testing.assert_allclose(jf.tau_link, jr.tau_link, rtol=1e-10, atol=1e-10)
