"""Protections (docs/faults.md): each one provoked in closed loop with the real Plant.

The cores are composed here in the architecture's update order (docs/architecture.md) with the
fault wiring of docs/faults.md: an axis trip (``SpeedCommand.enabled`` False) disables the servo;
the measured joint position is checked against the soft limits at every main tick.
Expected trip instants are hand-computed from the parameter file.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scara_axis.controller import AxisController
from scara_common import msgfields as wire
from scara_common.composition import Runner
from scara_common.faults import Fault, Watchdog, check_soft_limits, faults_from_status, pwm_off_schedule, soft_limits
from scara_common.kinematics import joint_to_counts
from scara_common.params import load_robot
from scara_common.records import TOPIC_PWM, TOPIC_SETPOINT, TOPIC_SPEED_COMMAND, Encoder, Setpoint
from scara_common.timebase import tick_s
from scara_main.controller import MainController
from scara_main.job import load_job
from scara_main.planner import Plan
from scara_plant.plant import Plant
from scara_servo.driver import ServoDriver

DEG = math.pi / 180.0
OFF_STATES = ((0, 0, 0, 0),)


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _plan(params, tmp_path: Path, points: dict[str, list[float]], motions: str, settle: float = 0.1) -> Plan:
    pts = "\n".join(f"  {k}: {{joints: {v}}}" for k, v in points.items())
    text = f"job: t\nrobot: null\npoints:\n{pts}\nstart: {next(iter(points))}\nmotions:\n{motions}\nsettle: {settle}\n"
    path = tmp_path / "job.yaml"
    path.write_text(text)
    return Plan(params, load_job(path, params))


class Rig:
    """Main, axis, servo and plant composed on their schedules (scara_common.composition.Runner, the
    in-process engine's composition), recording what the faults tests look at."""

    def __init__(self, params, plan: Plan, plant: Plant) -> None:
        self.params = params
        self.main = MainController(params, plan)
        self.axis = AxisController(params, start_counts=self.main.initial_counts)
        self.servo = ServoDriver(params)
        self.plant = plant
        self.setpoints: dict[int, object] = {}
        self.commands: dict[int, object] = {}
        self.schedules: list = []
        self.currents: list[np.ndarray] = []
        self.runner = Runner([self.plant, self.main, self.axis, self.servo], self._emit)

    def _emit(self, topic: str, k: int, value: object) -> None:
        if topic == TOPIC_SETPOINT:
            self.setpoints[k] = value
        elif topic == TOPIC_SPEED_COMMAND:
            self.commands[k] = value
        elif topic == TOPIC_PWM:
            self.schedules.append(value)
            self.currents.append(self.plant.joint_state().i_A)

    def run(self, end_tick: int) -> None:
        """Run every tick before ``end_tick``."""
        self.runner.pump(until=end_tick)


def _origin(tick: int) -> Setpoint:
    """A setpoint at the encoder origin."""
    return Setpoint(tick, (0, 0, 0, 0), 0.0, (0.0,) * 4, (0.0,) * 4)


def _only_fault(core, unit: str, axis: str, kind: str) -> Fault:
    assert len(core.faults) == 1, [f.message for f in core.faults]
    f = core.faults[0]
    assert (f.unit, f.axis, f.kind) == (unit, axis, kind)
    return f


def _reported(core, fault: Fault) -> None:
    """status() carries level ERROR and the fault, and survives the /diagnostics encoding."""
    st = core.status()
    assert st["level"] == "2" and st["state"] in ("tripped", "disabled") and st["faults"] == str(len(core.faults))
    assert fault.kind in st["message"] or fault.kind in st.get("message", "")
    ds = wire.status_from_mapping("node", st)
    assert ds.level == wire.LEVEL_ERROR and ds.message == st["message"]
    assert faults_from_status(ds.values) == core.faults
    d = fault.to_dict()
    assert d["tick"] == fault.tick and d["time_s"] == pytest.approx(fault.tick * 2e-4, abs=1e-15)
    assert d["unit"] == fault.unit and d["axis"] == fault.axis and d["kind"] == fault.kind


def _freewheeling(rig: Rig) -> None:
    """After PWM off every armature is shorted: its current is the dynamic-braking current
    -Kb w / R (quasi-static; it lags w by L/R = 0.4-1.6 ms, hence the 15 % while a joint still
    coasts down). Z (no brake) sinks under gravity at the speed where that current carries the
    weight (Z positive is down)."""
    js = rig.plant.joint_state()
    for i, m in enumerate(rig.params.motors):
        brake = -m.kb_V_s_per_rad * js.omega_m[i] / m.resistance_ohm
        assert abs(js.i_A[i] - brake) <= 0.15 * abs(brake) + 1e-4, i
    assert js.qd[2] > 0.0 and js.i_A[2] < 0.0


# --------------------------------------------------------------------------- following error


def test_blocked_joint_trips_following_error_and_pwm_off(params, tmp_path):
    """A blocked A joint with a full-speed PTP: the reference runs away from the encoder counts."""
    plan = _plan(params, tmp_path, {"p0": [0, 0, 0, 0], "p1": [90, 0, 0, 0]},
                 "  - {type: ptp, to: p1, speed: 100}")
    rig = Rig(params, plan, Plant(params, q0=plan.q_start, locked_axes=(0,)))
    rig.run(3200)
    pr = params.protection
    lim, n = pr.following_error_limit_counts[0], pr.following_error_samples
    # Hand-computed trip sample: A never moves (counts stay c0); r_k follows the documented
    # interpolation of the setpoints S_n = counts(theta_d(t_{80 n + 80})).
    c0 = joint_to_counts(params, plan.q_start, rounding="floor")[0]
    s_prev, over, expect = rig.main.initial_counts[0], 0, None
    for k in range(0, 3200, 8):
        n_sp, j = k // 80, (k % 80) // 8
        s_n = joint_to_counts(params, plan.sample(tick_s(80 * n_sp + 80))[0], rounding="nearest")[0]
        if j == 0 and k:
            s_prev = joint_to_counts(params, plan.sample(tick_s(80 * n_sp))[0], rounding="nearest")[0]
        d = (j + 1) * (s_n - s_prev)
        r = s_prev + int(math.copysign(math.floor(abs(d) / 10 + 0.5), d))
        over = over + 1 if abs(r - c0) > lim else 0
        if over == n:
            expect = k
            break
    assert expect is not None
    f = _only_fault(rig.axis, "axis", "A", "following_error")
    assert f.tick == expect
    assert dict(f.values)["limit_counts"] == str(lim) and int(dict(f.values)["following_error_counts"]) > lim
    # safe state: zero speed command (disabled) from the trip on, servo disabled, PWM off
    for k, cmd in rig.commands.items():
        if k >= f.tick:
            assert cmd.da_code == (0, 0, 0, 0) and cmd.volts == (0.0, 0.0, 0.0, 0.0) and not cmd.enabled
        else:
            assert cmd.enabled
    assert rig.servo.disabled_by == Fault(f.tick, "servo", None, "disabled") and not rig.servo.faults
    for s in rig.schedules[f.tick + 1:]:
        assert s.states == OFF_STATES and s.duty == (0.0,) * 4
    _freewheeling(rig)
    _reported(rig.axis, f)
    assert rig.servo.status()["state"] == "disabled" and rig.servo.status()["level"] == "2"
    assert not rig.main.faults and not rig.plant.faults


def test_following_error_needs_the_filter_time(params):
    """One sample above the limit does not trip; ``following_error_samples`` consecutive ones do."""
    ax = AxisController(params, start_counts=(0, 0, 0, 0))
    lim, n = params.protection.following_error_limit_counts[1], params.protection.following_error_samples
    sp = _origin(0)
    ax.step(0, (0, -(lim + 1), 0, 0), sp)                 # B: e = lim + 1 once
    for k in range(8, 80, 8):
        ax.step(k, (0, 0, 0, 0), None)
    assert not ax.tripped
    for i in range(n):
        k = 80 + 8 * i
        ax.step(k, (0, lim + 1, 0, 0), _origin(k) if k % 80 == 0 else None)   # e = -(lim + 1)
        assert ax.tripped == (i == n - 1)
    f = _only_fault(ax, "axis", "B", "following_error")
    assert f.tick == 80 + 8 * (n - 1) and dict(f.values)["following_error_counts"] == str(-(lim + 1))


# --------------------------------------------------------------------------- overcurrent, I2t


def test_stiff_current_gain_trips_overcurrent(params, tmp_path):
    """Current-loop Kp x 30 on A: Kp T / L = 12, the discrete loop is unstable and the current
    oscillates between the bus-voltage limits until the sensed current exceeds overcurrent_A.
    (A stiff SPEED gain cannot do it: I_d is limited and the current loop does not overshoot.)"""
    kp = params.gains.current_kp
    g = dataclasses.replace(params.gains, current_kp=(30.0 * kp[0],) + tuple(kp[1:]))
    stiff = dataclasses.replace(params, gains=g)
    plan = _plan(stiff, tmp_path, {"p0": [0, 0, 0, 0], "p1": [30, 0, 0, 0]}, "  - {type: ptp, to: p1, speed: 100}")
    rig = Rig(stiff, plan, Plant(stiff, q0=plan.q_start))
    rig.run(800)
    f = _only_fault(rig.servo, "servo", "A", "overcurrent")
    meas, lim = (float(dict(f.values)[k]) for k in ("current_A", "limit_A"))
    assert lim == stiff.protection.overcurrent_A[0] and abs(meas) > lim
    assert abs(rig.currents[f.tick][0]) > lim * 0.9      # the plant's own current at that tick
    for s in rig.schedules[f.tick:]:                     # PWM off from the tripping tick on
        assert s.states == OFF_STATES
    _freewheeling(rig)
    _reported(rig.servo, f)


def test_stall_at_current_limit_trips_i2t_after_hand_computed_time(params, tmp_path):
    """Blocked A with a constant 200-count position error: the speed integrator drives I_d to the
    current limit (16 A) and holds it. First-order I^2t from X = 0:
    t_trip = -tau ln(1 - (I_rated / I)^2), tau = 40 s, I_rated = 6.5 / 1.21 A."""
    plan = _plan(params, tmp_path, {"p0": [10, 0, 0, 0]}, "  []", settle=5.3)
    q0 = plan.q_start + np.array([200 * 2 * math.pi / 4000 / 100, 0, 0, 0])   # 200 counts ahead
    rig = Rig(params, plan, Plant(params, q0=q0, locked_axes=(0,)))
    tau, i_rated, i_lim = 40.0, 6.5 / 1.21, params.drive.current_limit_A[0]
    t_hand = -tau * math.log(1.0 - (i_rated / i_lim) ** 2)          # 4.784 s
    rig.run(round(5.3 / 2e-4))
    f = _only_fault(rig.servo, "servo", "A", "i2t")
    # the current needs ~20 ms to reach the limit (speed PI ramp): the trip comes that much later
    assert t_hand <= f.time_s <= t_hand + 0.04
    assert float(dict(f.values)["equivalent_current_A"]) == pytest.approx(i_rated, rel=1e-3)
    cur = np.array(rig.currents)
    assert np.abs(np.abs(cur[f.tick - 1000:f.tick, 0]) - i_lim).max() < 0.2     # stalled at the limit
    assert not rig.axis.faults                                             # 200 counts << limit
    for s in rig.schedules[f.tick:]:
        assert s.states == OFF_STATES
    assert abs(cur[-1, 0]) < 1e-3
    _reported(rig.servo, f)


def test_anti_windup_recovers_without_overshoot_after_current_limit(params):
    """Speed step of 2000 rpm on A (servo + real plant): I_d sits at the current limit for ~60 ms;
    when the limit releases the speed settles with ~1 % overshoot, against ~70 % with a naive
    integrator. The current loop never exceeds the limit either (no overcurrent trip)."""

    def step_response(anti_windup: bool) -> tuple[float, int, ServoDriver]:
        servo, plant = ServoDriver(params, speed_anti_windup=anti_windup), Plant(params)
        w_max, limited = 0.0, 0
        for k in range(2500):
            sched = servo.step(k, plant.sense(k), (5.0, 0.0, 0.0, 0.0) if k == 0 else None)
            if k % 5 == 0:
                limited += servo.speed_pi.saturated[0]
            plant.advance(k, sched)
            w_max = max(w_max, float(plant.joint_state().omega_m[0]))
        return w_max, limited, servo

    target = 0.5 * params.motors[0].max_speed_rad_s        # 5 V of 10 V = 2000 rpm
    w_aw, lim_aw, servo = step_response(True)
    w_naive, _, _ = step_response(False)
    assert lim_aw >= 30                                      # >= 30 ms at the current limit
    assert (w_aw - target) / target < 0.03
    assert (w_naive - target) / target > 0.3
    assert not servo.faults and servo.status()["level"] == "0"


# --------------------------------------------------------------------------- soft limits


def test_check_soft_limits_hand_values(params):
    lo, hi = soft_limits(params)[0]
    assert hi == pytest.approx(121.0 * DEG) and lo == pytest.approx(-121.0 * DEG)
    assert soft_limits(params)[2] == pytest.approx((-0.001, 0.151))
    assert check_soft_limits(params, [120.9 * DEG, 0, 0.1505, 0]) is None
    f = check_soft_limits(params, [0, 0, 0.1512, 0], tick=400)
    assert (f.unit, f.axis, f.kind, f.tick) == ("main", "Z", "soft_limit", 400)
    assert dict(f.values) == {"measured_position": "151.2 mm", "limit": "151 mm"}
    f = check_soft_limits(params, [0, -141.5 * DEG, 0, math.nan])
    assert f.axis == "B" and dict(f.values)["limit"] == "-141 deg"
    assert check_soft_limits(params, [0, 0, 0, math.nan]).axis == "W"


def test_measured_soft_limit_trips_main_which_holds(params, tmp_path):
    """A holds at 119.5 deg; at t = 0.1 s the joint is pushed to 121.5 deg (beyond 120 + 1)."""
    plan = _plan(params, tmp_path, {"p0": [119.5, 0, 0, 0], "p1": [100, 0, 0, 0]},
                 "  - {type: ptp, to: p1, speed: 50, dwell: 0.1}")
    rig = Rig(params, plan, Plant(params, q0=plan.q_start))
    rig.run(480)
    y = rig.plant.state
    y[4] = 121.5 * DEG * params.motors[0].gear_ratio
    rig.plant.set_state(y)
    rig.run(1600)
    f = _only_fault(rig.main, "main", "A", "soft_limit")
    # the main controller checks the sensors of 480 at its next step (560, its input is one period
    # behind): the fault is stamped with the measurement, setpoint 480 was the last one moving on
    assert f.tick == 480 and dict(f.values)["limit"] == "121 deg"
    held = rig.setpoints[480].counts
    for k in range(560, 1600, 80):
        assert rig.setpoints[k].counts == held and rig.setpoints[k].qd_des == (0.0,) * 4
    assert held != joint_to_counts(params, plan.sample(tick_s(640))[0], rounding="nearest")
    _reported(rig.main, f)
    assert rig.main.status()["phase"] == "stopped"


def test_commanded_soft_limit_trips_main(params, tmp_path):
    """A plan that (by fault injection) commands A beyond its soft limit: the setpoint is refused
    and the previous one held."""
    plan = _plan(params, tmp_path, {"p0": [0, 0, 0, 0], "p1": [10, 0, 0, 0]}, "  - {type: ptp, to: p1, speed: 10}")
    sample = plan.sample

    def rogue(t):
        q, qd, qdd = sample(t)
        late = (np.asarray(t) >= 0.05).reshape(-1, 1)
        return q + late * np.array([125 * DEG, 0, 0, 0]), qd, qdd

    plan.sample = rogue
    main = MainController(params, plan)
    sps = [main.step(k) for k in range(0, 800, 80)]
    f = _only_fault(main, "main", "A", "soft_limit")
    # setpoint n targets t = 0.016 (n + 1) s: the first at or after 0.05 s is n = 3 (0.064 s)
    assert f.tick == 240 and dict(f.values)["limit"] == "121 deg" and "commanded_position" in dict(f.values)
    assert all(s.counts == sps[2].counts and s.qd_des == (0.0,) * 4 for s in sps[3:])
    _reported(main, f)


# --------------------------------------------------------------------------- watchdog, plant trip


def test_watchdog_counts_ticks_and_latches():
    wd = Watchdog(24, "servo", what="speed command")
    for k in (0, 8, 16):
        wd.kick(k)
        assert wd.check(k) is None
    assert wd.check(40) is None                     # 24 ticks since the last kick: still in time
    f = wd.check(41)
    assert (f.unit, f.kind, f.tick) == ("servo", "watchdog", 41)
    assert dict(f.values) == {"ticks_since_speed_command": "25", "timeout_ticks": "24"}
    assert wd.check(42) is None and wd.expired      # latched: reported once
    wd.reset()
    assert not wd.expired and wd.check(24) is None and wd.check(25) is not None
    with pytest.raises(ValueError):
        Watchdog(0, "servo")


def test_servo_watchdog_disables_and_plant_pwm_watchdog_brakes(params):
    """Servo: the speed command stream stops -> watchdog -> disable (PWM off). Plant: PWM stops
    -> trip -> freewheel; the spinning motor brakes dynamically (I = -Kb w / R opposes w)."""
    pr = params.protection
    servo, plant = ServoDriver(params), Plant(params)
    wd = Watchdog(pr.servo_watchdog_ticks, "servo", what="speed command")
    for k in range(400):
        cmd = (2.0, 0.0, 0.0, 0.0) if (k % 8 == 0 and k < 200) else None
        if cmd is not None:
            wd.kick(k)
        f = wd.check(k)
        if f is not None:
            servo.disable(f)
        sched = servo.step(k, plant.sense(k), cmd)
        if k > 192 + pr.servo_watchdog_ticks:
            assert sched.states == OFF_STATES
        plant.advance(k, sched)
    f = _only_fault(servo, "servo", None, "watchdog")
    assert f.tick == 192 + pr.servo_watchdog_ticks + 1
    _reported(servo, f)

    # plant: spin A up with a steady schedule, then the PWM stops arriving
    plant = Plant(params)
    y = plant.state
    y[8] = 100.0                                     # A motor at 100 rad/s
    plant.set_state(y)
    pwd = Watchdog(pr.plant_watchdog_ticks, "plant", what="pwm")
    pwd.kick(0)                                      # the last schedule arrived at tick 0
    w0 = None
    for k in range(200):
        f = pwd.check(k)
        if f is not None:
            plant.trip(f)
            w0 = plant.joint_state().omega_m[0]
        # until the trip the power stage repeats the last schedule (here: bridges off)
        plant.advance(k, None if plant.tripped else pwm_off_schedule(k))
    f = _only_fault(plant, "plant", None, "watchdog")
    assert f.tick == pr.plant_watchdog_ticks + 1
    js = plant.joint_state()
    assert js.omega_m[0] < w0 and js.i_A[0] < 0          # braking current opposes the motion
    m = params.motors[0]
    # quasi-static I = -Kb w / R, lagging by L/R (1.5 ms) behind w, which decays with ~13 ms
    assert js.i_A[0] == pytest.approx(-m.kb_V_s_per_rad * js.omega_m[0] / m.resistance_ohm, rel=0.15)
    with pytest.raises(ValueError):
        Plant(params).advance(0, None)                   # no schedule while not tripped
    _reported(plant, f)


def test_reset_clears_trips(params):
    servo = ServoDriver(params)
    servo.disable(Fault(3, "servo", None, "watchdog"))
    assert servo.tripped and servo.status()["level"] == "2"
    servo.reset()
    assert not servo.tripped and servo.faults == [] and servo.status()["state"] == "ok"


def test_reset_clears_an_axis_trip(params):
    ax = AxisController(params, start_counts=(0, 0, 0, 0))
    lim, n = params.protection.following_error_limit_counts[0], params.protection.following_error_samples
    for i in range(n):   # A: e = lim + 1 on n consecutive samples
        ax.step(8 * i, (-(lim + 1), 0, 0, 0), _origin(0) if i == 0 else None)
    assert ax.tripped and ax.status()["level"] == "2" and not ax.last_command.enabled
    ax.reset()
    assert not ax.tripped and ax.faults == [] and ax.disabled_by is None
    st = ax.status()
    assert st["level"] == "0" and st["state"] == "ok" and st["faults"] == "0"
    fresh = AxisController(params, start_counts=(0, 0, 0, 0))
    for k in (0, 8, 16):   # from tick 0 again, exactly as a new controller
        sp = _origin(0) if k == 0 else None
        got, want = ax.step(k, (-50, 20, 0, 7), sp), fresh.step(k, (-50, 20, 0, 7), sp)
        assert got == want and got.enabled


def test_reset_clears_a_main_trip(params, tmp_path):
    plan = _plan(params, tmp_path, {"p0": [0, 0, 0, 0], "p1": [10, 0, 0, 0]}, "  - {type: ptp, to: p1, speed: 10}")
    main = MainController(params, plan)
    main.step(0)
    beyond = tuple(int(c) for c in joint_to_counts(params, np.array([125 * DEG, 0, 0, 0]), rounding="nearest"))
    held = main.step(80, Encoder(0, beyond))          # the measurement of tick 0 is past A's soft limit
    assert main.tripped and held.qd_des == (0.0,) * 4 and main.status()["phase"] == "stopped"
    main.reset()
    assert not main.tripped and main.faults == [] and main.disabled_by is None
    assert main.status()["state"] == "ok" and main.status()["phase"] == "idle"
    fresh = MainController(params, plan)
    assert [main.step(k) for k in (0, 80, 160)] == [fresh.step(k) for k in (0, 80, 160)]
    assert main.step(240).qd_des != (0.0,) * 4          # moving again, not holding


def test_reset_clears_a_plant_trip_and_a_late_pwm_is_applied_with_the_bridges_off(params):
    """A tripped plant ignores every schedule (bridges freewheel): a PWM that still arrives changes
    nothing; reset() restores the initial state and the need for a schedule."""
    from scara_servo.pwm import PwmGenerator

    gen = PwmGenerator(params)
    y0 = Plant(params).state
    y0[8] = 100.0                                    # A motor spinning: the freewheel brakes it
    late, off = Plant(params), Plant(params)
    for p in (late, off):
        p.set_state(y0)
        p.trip(Fault(0, "plant", None, "watchdog"))
    for k in range(50):
        late.advance(k, gen.schedule(k, (0.9, -0.9, 0.9, 0.9)))   # full drive arrives late
        off.advance(k, None)
    np.testing.assert_array_equal(late.state, off.state)
    assert late.joint_state().omega_m[0] < 100.0
    late.reset()
    fresh = Plant(params)
    assert not late.tripped and late.faults == [] and late.status()["state"] == "ok"
    np.testing.assert_array_equal(late.state, fresh.state)
    assert late.sense(0) == fresh.sense(0)
    with pytest.raises(ValueError):
        late.advance(0, None)                        # untripped again: the schedule is required
    s = gen.schedule(0, (0.5, 0.0, 0.0, 0.0))
    late.advance(0, s)
    fresh.advance(0, s)
    np.testing.assert_array_equal(late.state, fresh.state)


def test_reset_clears_a_servo_disable_from_outside(params):
    servo = ServoDriver(params)
    servo.step(0, Plant(params).sense(0), (1.0, 0.0, 0.0, 0.0))
    servo.disable()                                  # axis trip: disabled_by, no fault of its own
    assert servo.safe_state and servo.disabled_by is not None and not servo.faults
    servo.reset()
    assert not servo.safe_state and servo.disabled_by is None and servo.status()["state"] == "ok"


def test_default_tick_watchdogs_are_the_robot_files_and_never_expire_in_lockstep(params):
    """protection.watchdog_ms of the shipped robot file in whole ticks (docs/faults.md: servo 4.8 ms =
    24 ticks, plant 1.0 ms = 5 ticks); the servo's is longer than the oldest speed command a lockstep
    servo ever uses (a command every 8 ticks: at most 7 old), the plant's than one PWM period."""
    import yaml
    from scara_common.params import DEFAULT_PATH
    from scara_common.timebase import POSITION_TICKS, TICK_NS

    wd = yaml.safe_load(DEFAULT_PATH.read_text())["protection"]["watchdog_ms"]
    pr = params.protection
    assert pr.servo_watchdog_ticks * TICK_NS == round(wd["servo_speed_command"] * 1e6)
    assert pr.plant_watchdog_ticks * TICK_NS == round(wd["plant_pwm"] * 1e6)
    assert (pr.servo_watchdog_ticks, pr.plant_watchdog_ticks) == (24, 5)     # the documented defaults
    assert pr.servo_watchdog_ticks > POSITION_TICKS - 1 and pr.plant_watchdog_ticks >= 1
    servo_wd = Watchdog(pr.servo_watchdog_ticks, "servo", what="speed command")
    plant_wd = Watchdog(pr.plant_watchdog_ticks, "plant", what="pwm")
    for k in range(0, 2000):           # the lockstep rhythm: a command every 8 ticks, a PWM every tick
        if k % 8 == 0:
            servo_wd.kick(k)
        plant_wd.kick(k)
        assert servo_wd.check(k) is None and plant_wd.check(k) is None


def test_default_wall_watchdogs_are_ordered_below_the_stall_timeout():
    """Node defaults (docs/faults.md): servo 2 s < plant 3 s < the launcher's 5 s stall timeout, so a
    stopped stream is caught by the servo first and every trip is recorded before the run stops."""
    from scara_bringup.launcher import STALL_TIMEOUT_S
    from scara_ros.watchdog import PLANT_TIMEOUT_S, SERVO_TIMEOUT_S

    assert (SERVO_TIMEOUT_S, PLANT_TIMEOUT_S, STALL_TIMEOUT_S) == (2.0, 3.0, 5.0)
    assert SERVO_TIMEOUT_S < PLANT_TIMEOUT_S < STALL_TIMEOUT_S
