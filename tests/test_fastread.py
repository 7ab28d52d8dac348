"""scara_record.fastread: the bulk reader gives exactly what rosbags' Reader and deserialiser give."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from scara_common import msgfields as wire
from scara_common.records import Sensors
from scara_record import bag, fastread
from scara_record import cdr as messages

TOPICS = (wire.TOPIC_JOINT_STATES, wire.TOPIC_MOTOR_STATES, wire.TOPIC_SENSORS, wire.TOPIC_DIAGNOSTICS)


def _rosbags(path, topics=None):
    """(types, counts, {topic: (log ns, bytes)}) read through rosbags, the reference."""
    types, counts, out = {}, {}, {}
    with Reader(path) as r:
        for c in r.connections:
            types[c.topic] = c.msgtype
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        conns = [c for c in r.connections if topics is None or c.topic in topics]
        for conn, t, raw in r.messages(connections=conns):
            ts, ms = out.setdefault(conn.topic, ([], []))
            ts.append(t)
            ms.append(bytes(raw))
    return types, counts, out


@pytest.fixture(scope="module")
def bagdir(tmp_path_factory):
    """More than one chunk of messages: JointStates of three topics, clock, diagnostics."""
    path = tmp_path_factory.mktemp("fr") / "bag"
    rng = np.random.default_rng(3)
    with bag.BagWriter(path) as w:
        w.write(wire.encode_robot_description("<robot name='scara'/>"))
        for k in range(6000):
            w.write(wire.encode_sensors(Sensors(k, tuple(int(x) for x in rng.integers(-9999, 9999, 4)), (1, 2, 3, 4))))
            if k % 5:
                continue
            q, qd, e = rng.normal(size=(3, 4))
            w.write(wire.encode_joint_states(k, q, qd, e))
            w.write(wire.encode_motor_states(k, q * 10, qd, e))
            w.write(wire.encode_clock(k))
            if k % 500 == 0:
                w.write(wire.encode_node_diagnostics(k, wire.NODE_PLANT, {"tick": k, "faults": "[]"}))
    return path


def test_raw_messages_are_rosbags_messages(bagdir):
    """Every topic's log times and CDR bytes, in order; the types and counts of the bag's index."""
    types, counts, got = fastread.raw_messages(bagdir)
    rtypes, rcounts, ref = _rosbags(bagdir)
    assert types == rtypes and counts == rcounts and set(got) == set(types)   # declared topics, empty ones too
    assert {k for k, (t, _) in got.items() if len(t)} == set(ref)
    for topic, (t, ms) in ref.items():
        assert got[topic][0].tolist() == t and got[topic][1] == ms, topic
    assert sum(len(x) for _, m in got.values() for x in m) > 1 << 20    # more than one 1 MiB chunk
    _, _, some = fastread.raw_messages(bagdir, [wire.TOPIC_CLOCK, "/not/there"])
    assert set(some) == {wire.TOPIC_CLOCK}


def test_a_damaged_chunk_is_not_read_directly(bagdir, tmp_path):
    data = bytearray(next(bagdir.glob("*.mcap")).read_bytes())
    data[len(data) // 3] ^= 0xFF
    f = tmp_path / "x.mcap"
    f.write_bytes(bytes(data))
    assert fastread._from_mcap(f, None) is None


def test_joint_state_columns_are_the_deserialised_arrays(bagdir):
    _, _, got = fastread.raw_messages(bagdir)
    ts = messages.typestore()
    for topic in (wire.TOPIC_JOINT_STATES, wire.TOPIC_MOTOR_STATES):
        stamps, pos, vel, eff = fastread.joint_state_columns(got[topic][1])
        objs = [ts.deserialize_cdr(m, fastread.JOINT_STATE) for m in got[topic][1]]
        assert stamps.tolist() == [o.header.stamp.sec * 10**9 + o.header.stamp.nanosec for o in objs]
        for col, name in ((pos, "position"), (vel, "velocity"), (eff, "effort")):
            assert np.array_equal(col, np.array([getattr(o, name) for o in objs]))
    # mixed layouts (other names, array sizes, a frame id): each message through the deserialiser
    mixed = [messages.wire_to_cdr(wire.encode_joint_states(5, [1.0, 2.0, 3.0, 4.0], [0.5] * 4, [0.25] * 4)),
             messages.wire_to_cdr(wire.encode_motor_states(10, [1.5, 2.5, 3.5, 4.5], [1.0] * 4, [2.0] * 4))]
    odd = wire.encode_joint_states(15, [9.0, 8.0, 7.0, 6.0], [1.0] * 4, [3.0] * 4)
    odd.fields["header"]["frame_id"] = "base_link"
    mixed.append(messages.wire_to_cdr(odd))
    stamps, pos, vel, eff = fastread.joint_state_columns(mixed)
    assert stamps.tolist() == [5 * 200_000, 10 * 200_000, 15 * 200_000]
    assert pos[:, 0].tolist() == [1.0, 1.5, 9.0] and eff[:, 0].tolist() == [0.25, 2.0, 3.0]
    # equal length, one differing name byte: not the first one's layout
    a = messages.wire_to_cdr(wire.encode_joint_states(5, [1.0] * 4, [0.0] * 4, [0.0] * 4))
    b = bytearray(a)
    b[a.index(b"joint_a") + 6] = ord("x")
    stamps, pos, _, _ = fastread.joint_state_columns([a, bytes(b)])
    assert pos.tolist() == [[1.0] * 4] * 2
    assert [x.shape for x in fastread.joint_state_columns([])[1:]] == [(0, 0)] * 3
