"""Servo driver: pulse-count speed, PI speed loop with current limit, PI current loop with voltage
limit, PWM, and one whole step against hand-computed numbers."""

from __future__ import annotations

import dataclasses
import math

import pytest
from scara_common.params import load_robot
from scara_common.records import Sensors
from scara_servo.driver import ServoDriver

TWO_PI = 2.0 * math.pi
W_MAX = 4000 * TWO_PI / 60          # 418.879 rad/s (A, B, Z)
ZERO = (0, 0, 0, 0)


def pinned(speed_kp=0.05, speed_ki=10.0, current_kp=1.2, current_ki=800.0):
    """Values of the hand computations: CPR 4000/4000/2000/2000, w_max 4000/4000/4000/1500 rpm,
    12-bit A/Ds, Vmax 10 V, current FS 25/20/20/15 A, limits 16/13.5/11.5/9.5 A, DCV 60 V,
    PWM 100 us / 50 ns / dead 4 us / storage 2 us; the same gains on all four axes."""
    p = load_robot()
    rpm = (4000.0, 4000.0, 4000.0, 1500.0)
    cpr = (4000, 4000, 2000, 2000)
    motors = tuple(
        dataclasses.replace(m, max_speed_rad_s=r * TWO_PI / 60.0, counts_per_rev=c)
        for m, r, c in zip(p.motors, rpm, cpr, strict=True)
    )
    drive = dataclasses.replace(
        p.drive, speed_command_vmax_V=10.0, speed_ad_bits=12, current_adc_bits=12,
        current_adc_full_scale_A=(25.0, 20.0, 20.0, 15.0), current_limit_A=(16.0, 13.5, 11.5, 9.5),
        bus_voltage_V=60.0, pwm_carrier_period_ns=100_000, pwm_pulses_per_period=2,
        pwm_timer_resolution_ns=50, dead_time_ns=4_000, storage_time_ns=2_000,
    )
    four = lambda v: (float(v),) * 4   # noqa: E731
    gains = dataclasses.replace(
        p.gains, speed_kp=four(speed_kp), speed_ki=four(speed_ki), current_kp=four(current_kp),
        current_ki=four(current_ki),
    )
    return dataclasses.replace(p, motors=motors, drive=drive, gains=gains)


def test_pulse_count_speed():
    drv = ServoDriver(pinned(), start_counts=ZERO)
    seq = {0: ZERO, 1: (3, 1, 0, 0), 2: (9, 1, 2, 0), 3: (17, -2, 5, 0), 4: (28, -3, 8, 0),
           5: (40, -4, 10, 0), 6: (50, -4, 10, 1), 7: (60, -4, 10, 1), 8: (70, -4, 10, 2), 9: (85, -4, 10, 2),
           10: (100, -4, 10, 3)}
    speeds = {}
    for k, c in seq.items():
        drv.step(k, Sensors(k, c, ZERO), None)
        speeds[k] = drv.speed_rad_s.tolist()
    # only k % 5 == 0 measures; 1 count / 1 ms = 2 pi / (4000 * 1e-3) = 1.5708 rad/s (A, B),
    # 2 pi / (2000 * 1e-3) = 3.1416 rad/s (Z, W)
    assert speeds[0] == [0.0, 0.0, 0.0, 0.0]
    assert speeds[4] == [0.0, 0.0, 0.0, 0.0]                 # held between speed samples
    # k = 5: counts(5) - counts(0) = (40, -4, 10, 0) -> (62.832, -6.2832, 31.416, 0)
    assert speeds[5] == pytest.approx([40 * 1.5707963267948966, -4 * 1.5707963267948966,
                                       10 * 3.141592653589793, 0.0], rel=1e-14)
    assert speeds[9] == speeds[5]
    # k = 10: counts(10) - counts(5) = (60, 0, 0, 3) -> (94.248, 0, 0, 9.4248)
    assert speeds[10] == pytest.approx([60 * 1.5707963267948966, 0.0, 0.0, 3 * 3.141592653589793], rel=1e-14)


def test_first_window_uses_first_counts_when_no_start_given():
    drv = ServoDriver(pinned())
    drv.step(0, Sensors(0, (1000, 0, 0, 0), ZERO), None)
    assert drv.speed_rad_s.tolist() == [0.0] * 4
    for k in range(1, 6):
        drv.step(k, Sensors(k, (1000 + 2 * k, 0, 0, 0), ZERO), None)
    assert drv.speed_rad_s[0] == pytest.approx(10 * 1.5707963267948966, rel=1e-14)   # 10 counts / 1 ms


def test_speed_command_ad_and_hold():
    drv = ServoDriver(pinned(), start_counts=ZERO)
    drv.step(0, Sensors(0, ZERO, ZERO), None)                # no command yet -> 0 V
    assert drv.speed_command_rad_s.tolist() == [0.0] * 4
    assert drv.status()["speed_command_received"] == "false"
    for k in range(1, 5):
        drv.step(k, Sensors(k, ZERO, ZERO), [1.0, -2.0, 0.0, 12.0] if k == 1 else None)
    assert drv.speed_command_rad_s.tolist() == [0.0] * 4     # sampled only at k % 5 == 0
    drv.step(5, Sensors(5, ZERO, ZERO), None)                # the held command is sampled
    # 1.0 V -> 204.8 -> 205; -2.0 V -> -409.6 -> -410; 12 V -> clamped 2047 (W: w_max = 1500 rpm)
    assert drv.status()["speed_command_ad_code"] == "205, -410, 0, 2047"
    assert drv.speed_command_rad_s.tolist() == pytest.approx(
        [205 / 2048 * W_MAX, -410 / 2048 * W_MAX, 0.0, 2047 / 2048 * 1500 * TWO_PI / 60], rel=1e-14)


def test_speed_loop_current_limit_and_anti_windup():
    # Kp = 1 A s/rad, Ki = 100 A/rad (Ki T2 = 0.1 A per rad/s per sample)
    drv = ServoDriver(pinned(speed_kp=1.0, speed_ki=100.0), start_counts=ZERO)
    k = 0
    for _ in range(50):                                       # 10 speed samples at 5 V / -5 V, motor blocked
        drv.step(k, Sensors(k, ZERO, ZERO), [5.0, -5.0, 0.0, 0.0])
        k += 1
    # 5 V -> code 1024 -> w_cmd = W_MAX / 2 = 209.44 rad/s; u = 209.44 A >> 16 A -> I_d = 16 A
    assert drv.current_command_A.tolist()[:2] == [16.0, -13.5]
    assert drv.status()["current_limited_axes"] == "A,B"
    assert drv.speed_pi.integrator.tolist() == [0.0, 0.0, 0.0, 0.0]    # conditional integration froze it
    # command released to 0 V with the motor at rest: I_d = 0 at the next speed sample (no windup);
    # a naive integrator would hold 10 * 0.1 * 209.44 = 209 A and stay at the limit
    while k % 5:
        drv.step(k, Sensors(k, ZERO, ZERO), [0.0] * 4)
        k += 1
    drv.step(k, Sensors(k, ZERO, ZERO), [0.0] * 4)
    assert drv.current_command_A.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_current_loop_voltage_limit():
    # speed Kp = 1: I_d = 16 A (limited); current Kp = 10 V/A, Ki = 0: V = 10 * 16 = 160 V -> 60 V
    drv = ServoDriver(pinned(speed_kp=1.0, speed_ki=0.0, current_kp=10.0, current_ki=0.0), start_counts=ZERO)
    sched = drv.step(0, Sensors(0, ZERO, ZERO), [5.0, -5.0, 0.0, 0.0])
    assert drv.voltage_command_V.tolist()[:2] == [60.0, -60.0]
    assert drv.duty.tolist()[:2] == [1.0, -1.0]
    assert sched.duty[:2] == (0.96, -0.96)                    # PWM limit 1 - 2 * 2 us / 100 us
    assert drv.status()["voltage_limited_axes"] == "A,B"
    # measured current equal to the command: e = 0, V = 0
    drv.step(1, Sensors(1, ZERO, (1311, 0, 0, 0)), None)      # 1311 * 25 / 2048 = 16.0034 A
    assert drv.voltage_command_V[0] == pytest.approx(10.0 * (16.0 - 1311 * 25 / 2048), rel=1e-14)


def test_whole_step_hand_computed():
    # speed Kp 0.05 A s/rad, Ki 10 A/rad (Ki T2 = 0.01); current Kp 1.2 V/A, Ki 800 V/(A s) (Ki T3 = 0.16)
    drv = ServoDriver(pinned(), start_counts=ZERO)
    sched = drv.step(0, Sensors(0, ZERO, (82, -41, 0, 0)), [1.0, -2.0, 0.0, 0.0])
    # A/D:   A 1.0 V -> 205 -> w_cmd = 205/2048 * 418.879 = 41.9288 rad/s; B -2.0 V -> -410 -> -83.8576
    # speed: motor at rest -> e_w = w_cmd; I_d = 0.05 e_w: A 2.09644 A, B -4.19288 A
    wa, wb = 205 / 2048 * W_MAX, -410 / 2048 * W_MAX
    ia, ib = 0.05 * wa, 0.05 * wb
    assert drv.current_command_A.tolist()[:2] == pytest.approx([ia, ib], rel=1e-14)
    # current A/D: A 82 * 25/2048 = 1.0009765625 A; B -41 * 20/2048 = -0.400390625 A
    ea, eb = ia - 1.0009765625, ib + 0.400390625                   # 1.09546, -3.79249 A
    va, vb = 1.2 * ea, 1.2 * eb                                     # 1.31456 V, -4.55099 V
    assert drv.voltage_command_V.tolist() == pytest.approx([va, vb, 0.0, 0.0], rel=1e-14)
    assert drv.duty.tolist() == pytest.approx([va / 60, vb / 60, 0.0, 0.0], rel=1e-14)
    # PWM: A duty 0.021909 -> h = 21.909 -> 22 steps = 1100 ns: on 50000-1100+4000 = 52900, off 53100
    #      B duty -0.075850 -> h = 75.85 -> 76 steps = 3800 ns: on 50200, off 55800, state -1
    assert sched.starts_ns == (0, 50_200, 52_900, 53_100, 55_800, 150_200, 152_900, 153_100, 155_800)
    assert sched.states[:5] == ((0, 0, 0, 0), (0, -1, 0, 0), (1, -1, 0, 0), (0, -1, 0, 0), (0, 0, 0, 0))
    # tick 1, same sensors: I_d held; current integrator x1 = 0.16 e -> V = (1.2 + 0.16) e
    drv.step(1, Sensors(1, ZERO, (82, -41, 0, 0)), None)
    assert drv.voltage_command_V.tolist()[:2] == pytest.approx([1.36 * ea, 1.36 * eb], rel=1e-14)
    # ticks 2..5, motor still at rest: second speed sample x = 0.01 e_w -> I_d = 0.06 e_w
    for k in range(2, 6):
        drv.step(k, Sensors(k, ZERO, (82, -41, 0, 0)), None)
    assert drv.current_command_A.tolist()[:2] == pytest.approx([0.06 * wa, 0.06 * wb], rel=1e-14)


def test_tick_rules_and_reset():
    drv = ServoDriver(pinned())
    drv.step(0, Sensors(0, ZERO, ZERO), None)
    with pytest.raises(ValueError):
        drv.step(2, Sensors(2, ZERO, ZERO), None)           # skipped a tick
    with pytest.raises(ValueError):
        drv.step(1, Sensors(0, ZERO, ZERO), None)           # sensors of another tick
    with pytest.raises(ValueError):
        drv.step(1, Sensors(1, ZERO, ZERO), [1.0, 2.0])     # wrong length
    drv.step(1, Sensors(1, ZERO, ZERO), [1.0, 0.0, 0.0, 0.0])
    drv.reset()
    drv.step(0, Sensors(0, ZERO, ZERO), None)
    assert drv.speed_command_rad_s.tolist() == [0.0] * 4
