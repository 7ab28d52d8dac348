"""scara_record.fastcdr: the template codecs give the reference serialiser's bytes and the reference
decoders' values, and refuse (None) what the reference decoders refuse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scara_common import msgfields as mf
from scara_common.params import load_robot
from scara_common.records import Encoder, Payload, PwmSchedule, Sensors, Setpoint, SpeedCommand
from scara_record import cdr, fastcdr
from scara_servo.pwm import PwmGenerator

RNG = np.random.default_rng(5)


def _ints(n):
    return tuple(int(x) for x in RNG.integers(-2**40, 2**40, n))


def _floats(n):
    return tuple(float(x) for x in RNG.normal(0, 1e3, n))


class JS:   # a joint sample as the plant publishes it
    def __init__(self):
        self.q, self.qd, self.tau_link = _floats(4), _floats(4), _floats(4)
        self.theta_m, self.omega_m, self.tau_m = _floats(4), _floats(4), _floats(4)


def _values(k):
    js = JS()
    sp = Setpoint(k, _ints(4), 1.5, _floats(4), _floats(4))
    return {
        mf.TOPIC_SENSORS: Sensors(k, _ints(4), _ints(4)),
        mf.TOPIC_ENCODER: Encoder(k, _ints(4)),
        mf.TOPIC_SPEED_COMMAND: SpeedCommand(k, _ints(4), _floats(4), bool(k % 2)),
        mf.TOPIC_CURRENT_COMMAND: (k, _floats(4), _floats(4)),
        mf.TOPIC_JOINT_STATES: js,
        mf.TOPIC_MOTOR_STATES: js,
        mf.TOPIC_SETPOINT: sp,
        mf.TOPIC_PAYLOAD: Payload(k, 2.25),
        mf.TOPIC_DESIRED: sp,
        mf.TOPIC_CLOCK: k,
    }


@pytest.mark.parametrize("k", [0, 1, 7, 4999, 5_000_000_003])
def test_encode_equals_the_reference_serialiser(k):
    for topic, value in _values(k).items():
        want = cdr.wire_to_cdr(mf.encode(topic, k, value))
        assert fastcdr.encode(topic, k, value) == want, topic


def test_decode_equals_the_reference_decoders():
    for k in (0, 3, 123456):
        for topic, value in _values(k).items():
            if topic not in fastcdr.DECODABLE:
                continue
            data = cdr.wire_to_cdr(mf.encode(topic, k, value))
            got = fastcdr.decode(topic, data)
            want = mf.DECODERS[topic](mf.encode(topic, k, value).fields)
            if topic == mf.TOPIC_SETPOINT:   # NaN extras compare by their repr
                assert repr(got) == repr(want)
            else:
                assert got == want, topic


def test_decode_refuses_what_the_reference_refuses():
    s = mf.encode_sensors(Sensors(5, (1, 2, 3, 4), (5, 6, 7, 8)))
    s.fields["position"][1] = 2.5                      # not an integer count
    assert fastcdr.decode(mf.TOPIC_SENSORS, cdr.wire_to_cdr(s)) is None
    with pytest.raises(ValueError):
        mf.decode_sensors(s.fields)
    s = mf.encode_sensors(Sensors(5, (1, 2, 3, 4), (5, 6, 7, 8)))
    s.fields["header"]["stamp"]["nanosec"] += 1          # off the tick grid
    assert fastcdr.decode(mf.TOPIC_SENSORS, cdr.wire_to_cdr(s)) is None
    s = mf.encode_sensors(Sensors(5, (1, 2, 3, 4), (5, 6, 7, 8)))
    s.fields["name"][0] = "joint_x"                      # another layout
    assert fastcdr.decode(mf.TOPIC_SENSORS, cdr.wire_to_cdr(s)) is None
    e = mf.encode_speed_command(SpeedCommand(8, (1, 2, 3, 4), (0.1, 0.2, 0.3, 0.4)))
    e.fields["effort"][2] = 0.5                          # a drive enable must be 0 or 1
    assert fastcdr.decode(mf.TOPIC_SPEED_COMMAND, cdr.wire_to_cdr(e)) is None
    p = mf.encode_payload(Payload(80, 1.0))
    p.fields["position"][0] = -1.0
    assert fastcdr.decode(mf.TOPIC_PAYLOAD, cdr.wire_to_cdr(p)) is None
    assert fastcdr.decode(mf.TOPIC_SENSORS, b"\x00\x01\x00\x00" + b"\0" * 8) is None


def test_pwm_round_trip_on_random_schedules():
    gen = PwmGenerator(load_robot())
    seen = set()
    for trial in range(400):
        duty = RNG.uniform(-1.2, 1.2, 4) * (RNG.random(4) < 0.9)
        if trial < 2:
            duty = np.zeros(4) if trial == 0 else np.array([0.9, -0.6, 0.3, -0.15])
        s = gen.schedule(trial * 7, duty)
        seen.add(len(s.starts_ns))
        data = fastcdr.encode(mf.TOPIC_PWM, s.tick, s)
        assert data == cdr.wire_to_cdr(mf.encode_pwm(s))
        back = fastcdr.decode(mf.TOPIC_PWM, data)
        assert back == s and back.codes == s.codes
        # a schedule without codes encodes the same
        assert fastcdr.encode(mf.TOPIC_PWM, s.tick, PwmSchedule(s.tick, s.starts_ns, s.states, s.duty)) == data
    assert {1, 17} <= seen


def test_pwm_decode_refuses_invalid_schedules():
    good = PwmSchedule(3, (0, 1000), ((1, 0, 0, 0), (0, 0, 0, 0)), (0.5, 0.0, 0.0, 0.0))
    for bad in [PwmSchedule(3, (0, 1000), ((2, 0, 0, 0), (0, 0, 0, 0)), (0.5, 0.0, 0.0, 0.0)),   # state 2
                PwmSchedule(3, (0, 0), ((1, 0, 0, 0), (0, 0, 0, 0)), (0.5, 0.0, 0.0, 0.0)),      # not increasing
                PwmSchedule(3, (5, 900), ((1, 0, 0, 0), (0, 0, 0, 0)), (0.5, 0.0, 0.0, 0.0))]:   # not from 0
        fields = mf.encode_pwm(good).fields
        for j, (t, row) in enumerate(zip(bad.starts_ns, bad.states, strict=True)):
            fields["points"][j]["positions"] = [float(b) for b in row]
            fields["points"][j]["time_from_start"]["nanosec"] = t
        assert fastcdr.decode(mf.TOPIC_PWM, cdr.fields_to_cdr(mf.JOINT_TRAJECTORY, fields)) is None
    assert fastcdr.decode(mf.TOPIC_PWM, cdr.wire_to_cdr(mf.encode_pwm(good))) == good
    assert not math.isnan(good.duty[0])


def test_pwm_codec_is_thread_safe():
    # a sweep's dask workers can be threads of one process: each thread decodes its own messages
    import sys
    import threading

    gen = PwmGenerator(load_robot())
    work = [[gen.schedule(k, (0.1 * t + 0.01 * (k % 7), -0.2, 0.3, -0.4)) for k in range(200)] for t in range(4)]
    data = [[fastcdr.pwm_bytes(s) for s in w] for w in work]
    bad: list[int] = []

    def run(t: int) -> None:
        for _ in range(10):
            for s, b in zip(work[t], data[t], strict=True):
                got = fastcdr.pwm_from_bytes(b)
                if got is None or got.starts_ns != s.starts_ns or got.duty != s.duty or fastcdr.pwm_bytes(s) != b:
                    bad.append(t)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=run, args=(t,)) for t in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(old)
    assert not bad
