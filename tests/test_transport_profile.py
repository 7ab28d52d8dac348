"""The Fast DDS profile of the nodes (scara_ros/fastdds.xml): its shared-memory transport takes the
largest burst a compiled-host process sends at once (scara_bringup.compiled_host), and Fast DDS
really uses it (a profile it cannot read is only logged, and the defaults are used instead)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from scara_bringup.compiled_host import BATCH_MESSAGES, BLOCK_TICKS
from scara_bringup.launcher import DomainLock, ros_env
from scara_ros.qos import FASTDDS_PROFILE
from scara_ros.shm import remove_stale_segments
from testkit import compiled_runner, run_records

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
#: RTPS header and DATA submessage of one sample (bytes, upper bound: 20 + 24 + 4 + alignment)
RTPS_OVERHEAD = 96


def _shm() -> tuple[int, int]:
    """(segment_size, port_queue_capacity) of the profile's SHM transport."""
    root = ET.parse(FASTDDS_PROFILE).getroot()
    for d in root.iterfind("f:transport_descriptors/f:transport_descriptor", NS):
        if d.findtext("f:type", namespaces=NS) == "SHM":
            return int(d.findtext("f:segment_size", namespaces=NS)), int(d.findtext("f:port_queue_capacity",
                                                                                     namespaces=NS))
    raise AssertionError(f"{FASTDDS_PROFILE}: no SHM transport")


def test_shared_memory_takes_the_largest_burst():
    """A batch goes out once it holds BATCH_MESSAGES, after a run of the runner (up to BLOCK_TICKS
    ticks), so one burst is at most BATCH_MESSAGES - 1 + one run's records. The reader's port queue
    must take every descriptor of it and the writer's segment every sample, or the synchronous sends
    fail and the reliable protocol resends (fastdds.xml)."""
    cr = compiled_runner(block_ticks=BLOCK_TICKS)
    cr.rec.clear()
    cr.run(None)
    run = run_records(cr)
    assert cr.tick >= BLOCK_TICKS and len(run) > BLOCK_TICKS                      # a full block, several topics a tick
    burst = BATCH_MESSAGES - 1 + len(run)
    biggest = max(len(d) for _, d in run)
    nbytes = (BATCH_MESSAGES - 1) * (biggest + RTPS_OVERHEAD) + sum(len(d) + RTPS_OVERHEAD for _, d in run)
    segment, queue = _shm()
    assert queue >= burst, f"port_queue_capacity {queue} < a burst of {burst} messages"
    assert segment >= nbytes, f"segment_size {segment} < a burst of {burst} samples, {nbytes} B"


CHILD = """
import time
from scara_ros.qos import CONTROL, use_transport_profile
use_transport_profile()
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("scara_profile_probe")
node.create_publisher(String, "/scara_profile_probe", CONTROL)
print("up", flush=True)
time.sleep(60)
"""


@pytest.mark.ros
def test_nodes_use_the_profiles_shared_memory_segment():
    """A node process maps a Fast DDS segment of the profile's size (Fast DDS's default is 512 KB), and
    the removal of dead processes' segments leaves it alone."""
    segment, _ = _shm()
    lock = DomainLock()
    env = ros_env(lock.id)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    p = subprocess.Popen([sys.executable, "-c", CHILD], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        sizes: list[int] = []
        while time.monotonic() < deadline and p.poll() is None:
            maps = Path(f"/proc/{p.pid}/maps").read_text()
            files = {ln.split()[-1] for ln in maps.splitlines() if "/dev/shm/fastrtps_" in ln}
            sizes = [os.stat(f).st_size for f in files if "port" not in f and Path(f).exists()]
            if any(s >= segment for s in sizes):
                break
            time.sleep(0.1)
        assert p.poll() is None, p.communicate(timeout=10)[1][-2000:]
        assert any(s >= segment for s in sizes), f"segments mapped: {sizes} B, the profile asks {segment} B"
        remove_stale_segments()                  # a live node's segments are not stale (scara_ros.shm)
        assert all(Path(f).exists() for f in files)
    finally:
        lock.release()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
