"""The CDR readers of scara_ros.rclpy_msgs (template codec, reference fallback) equal the reference
path (rclpy + wire.decode_*), and scara_ros.tickstats accounts phases exclusively."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from scara_common import msgfields as wire
from scara_common.params import load_robot
from scara_record import fastcdr
from scara_record.cdr import fields_to_cdr
from scara_ros import rclpy_msgs as convert
from scara_ros import tickstats
from scara_servo.pwm import PwmGenerator

GEN = PwmGenerator(load_robot())
duty = st.floats(-1.0, 1.0, allow_nan=False)


def _reference_pwm(data: bytes):
    return wire.decode_pwm(convert._deserialize(data, wire.TOPIC_PWM))


@settings(max_examples=60, deadline=None)
@given(tick=st.integers(0, 10**7), d=st.tuples(duty, duty, duty, duty))
def test_pwm_from_cdr_equals_reference(tick, d):
    w = wire.encode_pwm(GEN.schedule(tick, d))
    data = fields_to_cdr(w.msgtype, w.fields)
    fast = fastcdr.decode(wire.TOPIC_PWM, data)
    assert fast is not None                      # the engine's layout takes the template codec
    assert fast == _reference_pwm(data)
    assert all(wire.BRIDGE_ROWS.get(r) is r for r in fast.states)
    assert convert.to_cdr(w) == data


def test_pwm_other_layouts_take_the_reference_path():
    w = wire.encode_pwm(GEN.schedule(3, (0.3, -0.2, 0.1, 0.5)))
    m = convert.to_msg(w)
    m.points[2].velocities = [1.0, 2.0, 3.0, 4.0]     # legal, not the engine's layout
    data = serialize_message(m)                       # rclpy appends trailing bytes
    assert fastcdr.decode(wire.TOPIC_PWM, data) is None
    assert convert.pwm_from_cdr(data) == wire.decode_pwm(m)
    m.points[1].positions = [2.0, 0.0, 0.0, 0.0]      # invalid bridge state: the reference error
    with pytest.raises(ValueError, match="bridge state"):
        convert.pwm_from_cdr(serialize_message(m))


ints = st.integers(-(2**40), 2**40)


@settings(max_examples=60, deadline=None)
@given(tick=st.integers(0, 10**7), c=st.tuples(ints, ints, ints, ints), a=st.tuples(ints, ints, ints, ints))
def test_sensors_from_cdr_equals_reference(tick, c, a):
    w = wire.encode_sensors(wire.Sensors(tick, c, a))
    data = fields_to_cdr(w.msgtype, w.fields)
    assert convert.sensors_from_cdr(data) == wire.decode_sensors(convert.to_msg(w))
    assert convert.cdr_stamp_tick(data) == tick


def test_sensors_non_integer_count_raises_like_the_reference():
    w = wire.encode_sensors(wire.Sensors(7, (1, 2, 3, 4), (5, 6, 7, 8)))
    w.fields["position"][2] = 3.5
    with pytest.raises(ValueError, match="integer expected"):
        convert.sensors_from_cdr(fields_to_cdr(w.msgtype, w.fields))


def test_phases_are_exclusive_and_closed_per_tick(tmp_path, monkeypatch):
    now = [0]
    monkeypatch.setattr(tickstats, "_ns", lambda: now[0])

    def advance(ns):
        now[0] += ns

    s = tickstats.TickStats("n", tmp_path)
    step, convert = tickstats.PHASE["step"], tickstats.PHASE["convert"]
    for k in range(3):
        advance(100 * (k + 1))      # in the initial phase (take)
        old = s.switch(step)
        advance(3000)
        inner = s.switch(convert)   # nested: charged to the inner phase
        advance(2000)
        s.switch(inner)
        advance(500)
        s.switch(old)
        s.close_ticks(k + 1)
    s.close_ticks(3)                # no tick completed since: nothing closed
    d = s.summary()
    assert d["ticks"] == 3
    assert list(s.ticks[tickstats.PHASES.index("convert")]) == [2000] * 3
    assert list(s.ticks[tickstats.PHASES.index("step")]) == [3500] * 3
    assert list(s.ticks[tickstats.PHASES.index("take")]) == [100, 200, 300]
    assert d["per_tick"]["step"]["mean_us"] == 3.5
    assert sum(d["total_ns"].values()) == now[0]
    assert tickstats.load_dir(tmp_path) == {} and s.dump().exists()
    assert set(tickstats.load_dir(tmp_path)) == {"n"}


def test_stats_are_off_without_the_environment_variable(tmp_path):
    assert tickstats.enabled("n", env={}) is None
    assert tickstats.enabled("n", env={tickstats.ENV: ""}) is None
    st = tickstats.enabled("n", env={tickstats.ENV: str(tmp_path)})
    assert st is not None and st.out_dir == tmp_path
