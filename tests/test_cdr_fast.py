"""scara_record.cdr's fast parsers of /scara/pwm and /scara/sensors equal the generic (rosbags) decoders.

ROS-free: the report and the sweeps read /scara/pwm through them; the generic reference is rosbags'
deserialisation + scara_common.msgfields.decode_*.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scara_common import msgfields as wire
from scara_common.params import load_robot
from scara_record import cdr
from scara_servo.pwm import PwmGenerator

GEN = PwmGenerator(load_robot())
duty = st.floats(-1.0, 1.0, allow_nan=False)
ints = st.integers(-(2**40), 2**40)


def _bytes(w: wire.WireMsg) -> bytes:
    return cdr.fields_to_cdr(w.msgtype, w.fields)


def _generic(data: bytes, topic: str):
    obj = cdr.deserialize(data, wire.TOPIC_TYPES[topic])
    return wire.decode_pwm(obj) if topic == wire.TOPIC_PWM else wire.decode_sensors(obj)


@settings(max_examples=60, deadline=None)
@given(tick=st.integers(0, 10**7), d=st.tuples(duty, duty, duty, duty))
def test_pwm_fast_equals_generic(tick, d):
    data = _bytes(wire.encode_pwm(GEN.schedule(tick, d)))
    fast = cdr.pwm_from_cdr_fast(data)
    assert fast is not None                      # the engine's layout takes the fast path
    assert fast == _generic(data, wire.TOPIC_PWM) == cdr.pwm_from_cdr(data)
    assert all(wire.BRIDGE_ROWS.get(r) is r for r in fast.states)
    assert cdr.cdr_stamp_tick(data) == tick


def test_pwm_other_layouts_take_the_generic_path():
    w = wire.encode_pwm(GEN.schedule(3, (0.3, -0.2, 0.1, 0.5)))
    w.fields["header"]["frame_id"] = "base"                        # legal, not the engine's layout
    data = _bytes(w)
    assert cdr.pwm_from_cdr_fast(data) is None
    assert cdr.pwm_from_cdr(data) == _generic(data, wire.TOPIC_PWM) == GEN.schedule(3, (0.3, -0.2, 0.1, 0.5))
    w.fields["points"][2]["velocities"] = [1.0, 2.0, 3.0, 4.0]     # read point by point, ignored as generically
    w.fields["header"]["frame_id"] = ""
    assert cdr.pwm_from_cdr_fast(_bytes(w)) == _generic(_bytes(w), wire.TOPIC_PWM)
    w.fields["points"][1]["positions"] = [2.0, 0.0, 0.0, 0.0]      # invalid bridge state: the generic error
    with pytest.raises(ValueError, match="bridge state"):
        cdr.pwm_from_cdr(_bytes(w))


@settings(max_examples=60, deadline=None)
@given(tick=st.integers(0, 10**7), c=st.tuples(ints, ints, ints, ints), a=st.tuples(ints, ints, ints, ints))
def test_sensors_fast_equals_generic(tick, c, a):
    data = _bytes(wire.encode_sensors(wire.Sensors(tick, c, a)))
    assert cdr.sensors_from_cdr_fast(data) == _generic(data, wire.TOPIC_SENSORS) == cdr.sensors_from_cdr(data)
    assert cdr.cdr_stamp_tick(data) == tick


def test_sensors_non_integer_count_raises_like_the_generic_decoder():
    w = wire.encode_sensors(wire.Sensors(7, (1, 2, 3, 4), (5, 6, 7, 8)))
    w.fields["position"][2] = 3.5
    assert cdr.sensors_from_cdr_fast(_bytes(w)) is None
    with pytest.raises(ValueError, match="integer expected"):
        cdr.sensors_from_cdr(_bytes(w))


def test_off_grid_stamp_is_not_a_tick():
    w = wire.encode_sensors(wire.Sensors(7, (1, 2, 3, 4), (5, 6, 7, 8)))
    w.fields["header"]["stamp"]["nanosec"] += 1
    assert cdr.cdr_stamp_tick(_bytes(w)) is None
    assert cdr.sensors_from_cdr_fast(_bytes(w)) is None
