"""scara_record.bag / messages: every topic written, read back with rosbags, types, counts, msgdefs."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rosbags.interfaces import QosDurability, QosHistory
from rosbags.rosbag2 import Reader
from scara_common import msgfields as wire
from scara_common.records import (
    TOPIC_CLOCK,
    TOPIC_DIAGNOSTICS,
    TOPIC_JOINT_STATES,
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
from scara_record import bag
from scara_record import cdr as messages


def one_of_each(tick: int) -> list[wire.WireMsg]:
    """One wire message per topic at ``tick`` (a multiple of 80)."""
    sp = Setpoint(tick, (10, -20, 30, 2**52), 4.0, (0.1, 0.2, 0.03, -0.4), (1.0, -1.0, 0.5, 0.0))
    sched = PwmSchedule(tick, (0, 4_050, 55_000, 104_050), ((1, 0, 0, -1), (0, 0, 0, 0), (1, 1, -1, 0), (0,) * 4),
                        (0.45, 0.1, -0.2, 0.0))
    return [
        wire.encode_setpoint(sp), wire.encode_payload(Payload(sp.tick, sp.payload_kg)), wire.encode_desired(sp),
        wire.encode_speed_command(SpeedCommand(tick, (100, -2048, 2047, 0), (0.48828125, -10.0, 9.9951171875, 0.0))),
        wire.encode_pwm(sched),
        wire.encode_sensors(Sensors(tick, (1, 2, 3, 4), (-5, 6, 7, 2047))),
        wire.encode_clock(tick),
        wire.encode_joint_states(tick, [0.1, 0.2, 0.01, 0.3], [1, 2, 3, 4], [5, 6, 7, 8]),
        wire.encode_motor_states(tick, [10, 20, 30, 40], [1, 2, 3, 4], [0.1, 0.2, 0.3, 0.4]),
        wire.encode_current_command(tick, [1, 2, 3, 4], [0.5, 0.6, 0.7, 0.8]),
        wire.encode_node_diagnostics(tick, wire.NODE_PLANT, {"tick": tick, "mode": "switched"}, level=wire.LEVEL_WARN),
    ]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("bag") / "bag"
    msgs = [wire.encode_robot_description("<robot name='scara'/>")]
    for n in range(3):
        msgs += one_of_each(80 * n)
    with bag.BagWriter(path, custom_data={"engine": "test"}) as w:
        for m in msgs:
            w.write(m)
    return path, msgs


def test_every_topic_reads_back_equal(written):
    path, msgs = written
    got = bag.read_bag(path)
    assert set(got) == set(wire.TOPIC_TYPES)
    for m in msgs:
        t, obj = got[m.topic].pop(0)
        assert t == m.stamp_ns == wire.log_time_ns(m)
        assert obj.__msgtype__ == m.msgtype
        assert messages.from_rosbags(obj) == m.fields
    assert all(not v for v in got.values())


def test_types_counts_msgdefs_qos(written):
    path, msgs = written
    with Reader(path) as r:
        assert r.message_count == len(msgs)
        by_topic = {c.topic: c for c in r.connections}
        for topic, msgtype in wire.TOPIC_TYPES.items():
            c = by_topic[topic]
            assert c.msgtype == msgtype
            assert c.msgcount == sum(m.topic == topic for m in msgs)
            assert c.msgdef.data.strip() and c.digest.startswith("RIHS01_")
        assert "float64[] position" in by_topic[TOPIC_SENSORS].msgdef.data
        assert "JointTrajectoryPoint" in by_topic[TOPIC_PWM].msgdef.data
        (q,) = by_topic[TOPIC_ROBOT_DESCRIPTION].ext.offered_qos_profiles
        assert q.durability == QosDurability.TRANSIENT_LOCAL and q.history == QosHistory.KEEP_LAST and q.depth == 1
        (q,) = by_topic[TOPIC_SENSORS].ext.offered_qos_profiles
        assert q.durability == QosDurability.VOLATILE and q.history == QosHistory.KEEP_ALL
    assert bag.topic_counts(path)[TOPIC_CLOCK] == 3
    assert list(path.glob("*.mcap")) and bag.STORAGE == "mcap"
    assert "storage_identifier: mcap" in (path / "metadata.yaml").read_text()


def test_direct_cdr_is_byte_identical_to_rosbags(written):
    _, msgs = written
    ts = messages.typestore()
    for m in msgs:
        assert messages.wire_to_cdr(m) == bytes(ts.serialize_cdr(messages.to_rosbags(m), m.msgtype)), m.topic


@pytest.mark.parametrize("n_points", [1, 2, 5, 17])
def test_direct_cdr_alignment_with_varied_lengths(n_points):
    ts = messages.typestore()
    starts = tuple(range(0, 1000 * n_points, 1000))
    s = PwmSchedule(3, starts, tuple((j % 3 - 1, 0, 1, -1) for j in range(n_points)), (0.1, 0.2, 0.3, 0.4))
    m = wire.encode_pwm(s)
    assert messages.wire_to_cdr(m) == bytes(ts.serialize_cdr(messages.to_rosbags(m), m.msgtype))
    d = wire.encode_diagnostics(0, [wire.DiagStatus("x" * k, values=(("k" * k, "v"),)) for k in range(1, 6)])
    assert messages.wire_to_cdr(d) == bytes(ts.serialize_cdr(messages.to_rosbags(d), d.msgtype))
    # the DiagnosticArray writer: levels, messages, empty values, non-ASCII, every string length mod 4
    statuses = [wire.DiagStatus("n" * k, k % 3, "m" * (k % 5), "h" * (k % 4),
                                tuple((f"k{j}" * (j % 3), "\u00b5" * (k + j)) for j in range(k % 4))) for k in range(8)]
    d = wire.encode_diagnostics(80, statuses)
    assert messages.wire_to_cdr(d) == bytes(ts.serialize_cdr(messages.to_rosbags(d), d.msgtype))


def test_write_raw_passthrough_and_log_time_from_cdr(tmp_path):
    ts = messages.typestore()
    src = one_of_each(160) + [wire.encode_robot_description("<robot/>")]
    raws = [(m.topic, bytes(ts.serialize_cdr(messages.to_rosbags(m), m.msgtype))) for m in src]
    for (topic, raw), m in zip(raws, src, strict=True):
        assert bag.log_time_from_cdr(wire.TOPIC_TYPES[topic], raw) == wire.log_time_ns(m)
    with bag.BagWriter(tmp_path / "raw") as w:
        for topic, raw in raws:
            w.write_raw(topic, None, raw)
    with Reader(tmp_path / "raw") as r:
        back = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
    assert sorted((t, topic, raw) for topic, t, raw in back) == sorted(
        (wire.log_time_ns(m), topic, raw) for (topic, raw), m in zip(raws, src, strict=True))


def test_joint_state_arrays(written):
    path, _ = written
    t, pos, vel, eff = bag.joint_state_arrays(path, TOPIC_JOINT_STATES)
    np.testing.assert_array_equal(t, [0.0, 80 * TICK_NS / 1e9, 160 * TICK_NS / 1e9])
    assert pos.shape == vel.shape == eff.shape == (3, 4)
    np.testing.assert_array_equal(pos[1], [0.1, 0.2, 0.01, 0.3])
    _, spos, svel, seff = bag.joint_state_arrays(path, TOPIC_SENSORS)
    assert svel.shape == (3, 0) and seff[0].tolist() == [-5, 6, 7, 2047]


def test_writer_rejects_unknown_topic_and_type(tmp_path):
    with bag.BagWriter(tmp_path / "b", {TOPIC_CLOCK: wire.CLOCK}) as w:
        with pytest.raises(ValueError, match="not declared"):
            w.write(wire.encode_sensors(Sensors(0, (0,) * 4, (0,) * 4)))
    with pytest.raises(ValueError, match="unknown message type"):
        bag.BagWriter(tmp_path / "c", {TOPIC_CLOCK: "nope/msg/Nope"})


@pytest.mark.parametrize("flushed", [False, True], ids=["unflushed", "flushed"])
def test_killed_writer_leaves_recoverable_bag(tmp_path, flushed):
    """A writer that dies without close(): its complete chunks are recovered and the bag reads again;
    after flush() nothing written is lost."""
    script = textwrap.dedent(f"""
        import os
        from scara_common import msgfields as wire
        from scara_common.records import Sensors
        from scara_record.bag import BagWriter
        w = BagWriter({str(tmp_path / 'dead')!r})
        for k in range(12000):
            w.write(wire.encode_sensors(Sensors(k, (k, 0, 0, 0), (0, 0, 0, 0))))
        if {flushed}:
            w.flush()
        os._exit(3)
    """)
    rc = subprocess.run([sys.executable, "-c", script], check=False).returncode
    assert rc == 3
    with pytest.raises(Exception):  # noqa: B017 - rosbags cannot open it (no metadata, no footer)
        Reader(tmp_path / "dead").open()
    counts = bag.recover_bag(tmp_path / "dead", tmp_path / "fixed")
    n = counts[TOPIC_SENSORS]
    if flushed:
        assert n == 12000
    else:
        assert 5000 < n < 12000  # everything but the chunk still in memory (and the file buffer)
    _, pos, _, _ = bag.joint_state_arrays(tmp_path / "fixed", TOPIC_SENSORS)
    np.testing.assert_array_equal(pos[:, 0], np.arange(n))
    assert counts[TOPIC_DIAGNOSTICS] == 0


def test_memory_flat_chunks_written_while_running(tmp_path):
    """The file grows during the run (chunks are flushed, not buffered until close)."""
    w = bag.BagWriter(tmp_path / "grow")
    mcap = tmp_path / "grow" / "grow.mcap"
    sizes, pending = [], 0
    for k in range(20000):
        w.write(wire.encode_sensors(Sensors(k, (k, 0, 0, 0), (0, 0, 0, 0))))
        pending = max(pending, w.pending_bytes)
        if k % 5000 == 4999:
            w.flush()
            sizes.append(mcap.stat().st_size)
    w.close()
    assert sizes[0] > 0 and all(b > a for a, b in zip(sizes, sizes[1:], strict=False))
    assert pending < 2**20 + 1024  # at most one 1 MiB chunk in memory


def test_metadata_yaml_is_pyyaml_text(written, tmp_path):
    """The bag's YAML (metadata.yaml, the rosbag2 metadata record, the QoS channel metadata) is written
    directly where it can be: the text is PyYAML's ``dump(default_flow_style=False)``, byte for byte;
    values it does not write plain (floats, spaces, '=', YAML 1.1 keywords) go to PyYAML itself."""
    import yaml

    path, _ = written
    text = (path / "metadata.yaml").read_text()
    info = yaml.safe_load(text)
    assert text == yaml.dump(info, default_flow_style=False)
    meta = info["rosbag2_bagfile_information"]
    assert bag._block_yaml(meta) == yaml.dump(meta, default_flow_style=False)     # the direct path, not PyYAML
    assert bag._block_yaml(info) == text
    with pytest.raises(bag._NotPlain):
        bag._block_yaml({"a": [[1, 2]]})
    odd = {"delays": "plant.pwm=2,servo.speed_command=3", "f": 1.5, "s": "two words", "t": "true", "n": "12",
           "e": "", "z": None, "b": False, "l": [], "d": {}, "k": [{"x": {"y": "/a/b"}, "w": -3}], "dash": "-x",
           "seq": ["a.mcap", 3, None, "", {}], "nested": [[1]]}
    for k, v in odd.items():
        doc = {"top": {k: v, "name": "RIHS01_ab12"}}
        assert bag._yaml_dump(doc) == yaml.dump(doc, default_flow_style=False), k
    w = bag.BagWriter(tmp_path / "b", custom_data={"link_delay_ticks": "plant.pwm=2", "engine": "inprocess"})
    w.close()
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    assert text == yaml.dump(yaml.safe_load(text), default_flow_style=False)
