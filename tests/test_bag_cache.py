"""bag.py's per-process caches write what rosbags itself writes (connection records, metadata YAML)."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from scara_common.msgfields import TOPIC_TYPES
from scara_record import bag
from scara_record import cdr as messages
from scara_record.bag import BagWriter, qos_for


def _raw_rosbags(path: Path) -> None:
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_custom_data("engine", "x")
    w.open()
    ts = messages.typestore()
    conns = {topic: w.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=[qos_for(topic)])
             for topic, msgtype in TOPIC_TYPES.items()}
    w.write(conns["/clock"], 5, b"\x00\x01\x00\x00" + bytes(8))
    w.close()


def test_cached_connections_give_rosbags_bytes(tmp_path: Path) -> None:
    _raw_rosbags(tmp_path / "ref")
    ref = (tmp_path / "ref" / "ref.mcap").read_bytes()
    for r in range(2):   # the second bag comes from the caches
        d = tmp_path / f"r{r}" / "ref"
        d.parent.mkdir()
        w = BagWriter(d, custom_data={"engine": "x"})
        w.write_raw("/clock", 5, b"\x00\x01\x00\x00" + bytes(8))
        w.close()
        assert (d / "ref.mcap").read_bytes() == ref
        assert (d / "metadata.yaml").read_text() == (tmp_path / "ref" / "metadata.yaml").read_text()


@pytest.mark.parametrize("ints", [(0, 0, 0), (1_216_000_000, 123, 45_678), (2**63 - 1, 10**18, 7)])
def test_metadata_template_equals_a_direct_dump(ints: tuple[int, int, int]) -> None:
    dur, start, count = ints
    topics = [{"topic_metadata": {"name": f"/t{i}", "type": "std_msgs/msg/String", "serialization_format": "cdr",
                                  "offered_qos_profiles": [{"depth": i, "ok": False}],
                                  "type_description_hash": "RIHS01_" + "ab" * 32},
               "message_count": count * i} for i in range(3)]
    for custom in ({"mode": "averaged"}, {"mode": "switched", "n": "1"}):
        info = {"version": 9, "storage_identifier": "mcap", "relative_file_paths": ["bag.mcap"],
                "duration": {"nanoseconds": dur}, "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": 3 * count, "topics_with_message_count": topics, "compression_format": "",
                "compression_mode": "",
                "files": [{"path": "bag.mcap", "starting_time": {"nanoseconds_since_epoch": start},
                           "duration": {"nanoseconds": dur}, "message_count": 3 * count}],
                "custom_data": custom, "ros_distro": "rosbags"}
        for _ in range(2):   # built, then from the cache
            assert bag._dump_metadata(info) == (bag._yaml_dump(info),
                                                bag._yaml_dump({"rosbag2_bagfile_information": info}))
