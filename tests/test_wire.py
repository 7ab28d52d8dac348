"""scara_common.msgfields: encode/decode round trips, integer exactness, rejection of bad messages."""

from __future__ import annotations

import array
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from scara_common import msgfields as wire
from scara_common.records import (
    JOINT_NAMES,
    TOPIC_CLOCK,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    Payload,
    PwmSchedule,
    Sensors,
    Setpoint,
    SpeedCommand,
)
from scara_common.timebase import TICK_NS

BIG = 2**52
ints4 = st.tuples(*[st.integers(-(2**53) + 1, 2**53 - 1)] * 4)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
floats4 = st.tuples(*[finite] * 4)
ticks = st.integers(0, 10**9)


@given(ticks, ints4, ints4)
def test_sensors_round_trip_exact(tick, counts, codes):
    rec = Sensors(tick, counts, codes)
    msg = wire.encode_sensors(rec)
    assert msg.topic == TOPIC_SENSORS and msg.msgtype == wire.JOINT_STATE
    assert msg.stamp_ns == tick * TICK_NS == wire.log_time_ns(msg)
    assert msg.fields["velocity"] == []
    back = wire.decode_sensors(msg.fields)
    assert back == rec
    assert all(type(c) is int for c in back.counts + back.current_adc)


def test_sensors_layout_by_hand():
    msg = wire.encode_sensors(Sensors(7, (1, -2, BIG, -BIG), (0, 2047, -2048, 5)))
    f = msg.fields
    assert f["header"] == {"stamp": {"sec": 0, "nanosec": 1_400_000}, "frame_id": ""}
    assert f["name"] == list(JOINT_NAMES)
    assert f["position"] == [1.0, -2.0, 4503599627370496.0, -4503599627370496.0]
    assert all(type(x) is float for x in f["position"] + f["effort"])
    assert f["effort"] == [0.0, 2047.0, -2048.0, 5.0]


def test_stamp_sec_nanosec_split():
    tick = 5000 * 7 + 3  # 7 s + 0.6 ms
    f = wire.encode_clock(tick).fields
    assert f == {"clock": {"sec": 7, "nanosec": 600_000}}
    assert wire.decode_clock(f) == tick


def test_integer_exactness_limit():
    # 2^52 and 2^53 - 1 survive; 2^53 is refused on encode (not exact in float64 neighbours)
    for n in (BIG, 2**53 - 1, -(2**53 - 1)):
        rec = Sensors(0, (n, 0, 0, 0), (0, 0, 0, 0))
        assert wire.decode_sensors(wire.encode_sensors(rec).fields).counts[0] == n
    with pytest.raises(ValueError, match="2\\^53"):
        wire.encode_sensors(Sensors(0, (2**53, 0, 0, 0), (0, 0, 0, 0)))


def _sensor_fields(**over):
    f = wire.encode_sensors(Sensors(10, (1, 2, 3, 4), (5, 6, 7, 8))).fields
    f.update(over)
    return f


def test_decode_rejects_non_integer_count():
    with pytest.raises(ValueError, match=r"/scara/sensors.position\[1\].*integer"):
        wire.decode_sensors(_sensor_fields(position=[1.0, 2.5, 3.0, 4.0]))
    with pytest.raises(ValueError, match="integer"):
        wire.decode_sensors(_sensor_fields(effort=[5.0, math.nan, 7.0, 8.0]))


def test_decode_rejects_off_grid_stamp():
    f = _sensor_fields(header={"stamp": {"sec": 0, "nanosec": 2_000_001}, "frame_id": ""})
    with pytest.raises(ValueError, match="tick grid"):
        wire.decode_sensors(f)
    with pytest.raises(ValueError, match="nanosec"):
        wire.decode_sensors(_sensor_fields(header={"stamp": {"sec": 0, "nanosec": 10**9}, "frame_id": ""}))


def test_decode_rejects_wrong_names_and_lengths():
    with pytest.raises(ValueError, match="name"):
        wire.decode_sensors(_sensor_fields(name=["joint_b", "joint_a", "joint_z", "joint_w"]))
    with pytest.raises(ValueError, match="expected 4"):
        wire.decode_sensors(_sensor_fields(position=[1.0, 2.0, 3.0]))


def test_decode_accepts_rclpy_like_objects():
    class T:
        sec, nanosec = 0, 2_000_000

    class H:
        stamp, frame_id = T(), ""

    class Msg:
        header = H()
        name = list(JOINT_NAMES)
        position = array.array("d", [1, 2, 3, 4])
        velocity = array.array("d")
        effort = array.array("d", [-1, 0, 1, 2])

    assert wire.decode_sensors(Msg()) == Sensors(10, (1, 2, 3, 4), (-1, 0, 1, 2))


@given(ticks.map(lambda n: n * 80), ints4, st.floats(0, 4), floats4, floats4)
def test_setpoint_payload_desired_round_trip(tick, counts, kg, q, qd):
    sp = Setpoint(tick, counts, kg, q, qd)
    m_sp, m_de = wire.encode_setpoint(sp), wire.encode_desired(sp)
    m_pl = wire.encode_payload(Payload(sp.tick, sp.payload_kg))
    assert {m.stamp_ns for m in (m_sp, m_pl, m_de)} == {tick * TICK_NS}
    assert m_pl.fields["name"] == ["payload"] and m_pl.fields["position"] == [kg]
    pl_back = wire.decode_payload(m_pl.fields)
    t_pl, kg_back = pl_back.tick, pl_back.kg
    t_de, q_back, qd_back = wire.decode_desired(m_de.fields)
    back = wire.decode_setpoint(m_sp.fields, payload_kg=kg_back, q_des=q_back, qd_des=qd_back)
    assert back == sp and t_pl == t_de == tick


def test_setpoint_alone_leaves_unknowns_nan():
    sp = wire.decode_setpoint(wire.encode_setpoint(Setpoint(80, (1, 2, 3, 4), 1.0, (0.0,) * 4, (0.0,) * 4)).fields)
    assert sp.counts == (1, 2, 3, 4) and sp.tick == 80
    assert math.isnan(sp.payload_kg) and all(math.isnan(x) for x in sp.q_des)


def test_payload_rejects_negative():
    with pytest.raises(ValueError, match="payload"):
        wire.encode_payload(Payload(0, -1.0))


@given(ticks.map(lambda n: n * 8), st.tuples(*[st.integers(-2048, 2047)] * 4), floats4)
def test_speed_command_round_trip(tick, codes, volts):
    cmd = SpeedCommand(tick, codes, volts)
    m = wire.encode_speed_command(cmd)
    assert m.fields["position"] == [float(c) for c in codes]
    assert wire.decode_speed_command(m.fields) == cmd



def test_speed_command_carries_the_drive_enable_in_effort():
    """docs/faults.md: effort[i] = 1.0 enabled, 0.0 tripped; empty effort (old bags) = enabled."""
    on = wire.encode_speed_command(SpeedCommand(8, (1, 2, 3, 4), (0.1, 0.2, 0.3, 0.4)))
    off = wire.encode_speed_command(SpeedCommand(16, (0,) * 4, (0.0,) * 4, enabled=False))
    assert on.fields["effort"] == [1.0] * 4 and off.fields["effort"] == [0.0] * 4
    assert wire.decode_speed_command(on.fields).enabled and not wire.decode_speed_command(off.fields).enabled
    old = dict(on.fields, effort=[])
    assert wire.decode_speed_command(old).enabled
    mixed = dict(on.fields, effort=[1.0, 0.0, 1.0, 1.0])
    assert not wire.decode_speed_command(mixed).enabled
    with pytest.raises(ValueError, match="enable"):
        wire.decode_speed_command(dict(on.fields, effort=[1.0, 0.5, 1.0, 1.0]))


@st.composite
def schedules(draw):
    n = draw(st.integers(1, wire.MAX_FTI))
    starts = sorted(draw(st.sets(st.integers(1, TICK_NS - 1), min_size=n - 1, max_size=n - 1)))
    states = tuple(tuple(draw(st.sampled_from((-1, 0, 1))) for _ in range(4)) for _ in range(n))
    duty = tuple(draw(st.floats(-1, 1)) for _ in range(4))
    return PwmSchedule(draw(ticks), (0, *starts), states, duty)


@given(schedules())
def test_pwm_round_trip(s):
    m = wire.encode_pwm(s)
    pts = m.fields["points"]
    assert m.topic == TOPIC_PWM and m.msgtype == wire.JOINT_TRAJECTORY
    assert len(pts) == len(s.starts_ns)
    assert pts[0]["effort"] == list(s.duty) and all(p["effort"] == [] for p in pts[1:])
    assert all(p["velocities"] == [] and p["accelerations"] == [] for p in pts)
    assert wire.decode_pwm(m.fields) == s


def test_pwm_time_from_start_layout():
    s = PwmSchedule(1, (0, 4_050, 199_950), ((1, 0, 0, 0), (0, 0, 0, 0), (-1, 1, 0, 0)), (0.5, 0.0, 0.0, 0.0))
    pts = wire.encode_pwm(s).fields["points"]
    assert [p["time_from_start"] for p in pts] == [{"sec": 0, "nanosec": n} for n in (0, 4_050, 199_950)]
    assert pts[2]["positions"] == [-1.0, 1.0, 0.0, 0.0]


@pytest.mark.parametrize("bad, match", [
    (dict(starts_ns=(5, 10), states=((0,) * 4,) * 2), "must be 0"),
    (dict(starts_ns=(0, 10, 10), states=((0,) * 4,) * 3), "increase"),
    (dict(starts_ns=(0, TICK_NS), states=((0,) * 4,) * 2), "increase"),
    (dict(starts_ns=tuple(range(0, 18 * 10, 10)), states=((0,) * 4,) * 18), "1..17"),
    (dict(starts_ns=(0,), states=((2, 0, 0, 0),)), "bridge state"),
])
def test_pwm_encode_rejects(bad, match):
    kw = dict(tick=0, starts_ns=(0,), states=((0, 0, 0, 0),), duty=(0.0,) * 4)
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        wire.encode_pwm(PwmSchedule(**kw))


def test_pwm_decode_rejects_fractional_state_and_effort_on_later_points():
    f = wire.encode_pwm(PwmSchedule(0, (0, 100), ((1, 0, 0, 0), (0, 0, 0, 0)), (0.5, 0, 0, 0))).fields
    f["points"][1]["positions"] = [0.5, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="integer"):
        wire.decode_pwm(f)
    f["points"][1]["positions"] = [0.0] * 4
    f["points"][1]["effort"] = [0.1] * 4
    with pytest.raises(ValueError, match="effort must be empty"):
        wire.decode_pwm(f)


def test_joint_motor_current_command_states():
    js = wire.encode_joint_states(5, [0.1, -0.2, 0.05, 1.0], [1, 2, 3, 4], [5, 6, 7, 8])
    assert wire.decode_joint_state_si(js.fields) == (5, (0.1, -0.2, 0.05, 1.0), (1.0, 2.0, 3.0, 4.0),
                                                       (5.0, 6.0, 7.0, 8.0))
    ms = wire.encode_motor_states(10, [1, 2, 3, 4], [0, 0, 0, 0], [0.1, 0.2, 0.3, 0.4])
    assert wire.decode_joint_state_si(ms.fields, ms.topic)[3] == (0.1, 0.2, 0.3, 0.4)
    cc = wire.encode_current_command(15, [10.0, 0, 0, 0], [1.5, 0, 0, -1.5])
    assert cc.fields["position"] == []
    assert wire.decode_current_command(cc.fields) == (15, (10.0, 0.0, 0.0, 0.0), (1.5, 0.0, 0.0, -1.5))
    with pytest.raises(ValueError, match="finite"):
        wire.encode_joint_states(0, [math.nan, 0, 0, 0], [0] * 4, [0] * 4)


def test_diagnostics_round_trip_and_value_text():
    st_ = wire.status_from_mapping("scara_plant", {"tick": 500, "payload_kg": 0.1, "axes": [1, 2],
                                                  "ok": True, "level": 2, "message": "overcurrent A"})
    assert st_.level == wire.LEVEL_ERROR and st_.message == "overcurrent A"
    assert st_.values == (("tick", "500"), ("payload_kg", "0.1"), ("axes", "[1, 2]"), ("ok", "true"))
    m = wire.encode_diagnostics(500, [st_, wire.DiagStatus("scara_axis")])
    assert m.stamp_ns == 500 * TICK_NS
    assert m.fields["status"][0]["values"][0] == {"key": "tick", "value": "500"}
    tick, back = wire.decode_diagnostics(m.fields)
    assert tick == 500 and back == (st_, wire.DiagStatus("scara_axis"))
    one = wire.encode_node_diagnostics(1000, wire.NODE_SERVO, {"x": 1})
    assert [s["name"] for s in one.fields["status"]] == ["scara_servo"]


def test_robot_description_and_log_time_rule():
    m = wire.encode_robot_description("<robot name='scara'/>")
    assert m.topic == TOPIC_ROBOT_DESCRIPTION and m.stamp_ns == 0 == wire.log_time_ns(m)
    assert wire.decode_robot_description(m.fields) == "<robot name='scara'/>"
    c = wire.encode_clock(12345)
    assert c.topic == TOPIC_CLOCK and wire.log_time_ns(c) == 12345 * TICK_NS


def test_every_topic_has_a_type():
    from scara_common import records as contract

    topics = {getattr(contract, n) for n in contract.__all__ if n.startswith("TOPIC_")}
    assert topics == set(wire.TOPIC_TYPES)


def test_negative_tick_rejected():
    with pytest.raises(ValueError, match="negative"):
        wire.encode_clock(-1)
