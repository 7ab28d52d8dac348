"""Removing the shared-memory segments dead Fast DDS participants left behind (scara_ros.shm): a
segment whose lock file is held stays, one whose holder is gone is removed with its lock file, and
anything that is not a participant's segment is not touched. (That a live node's real segment in
/dev/shm survives: tests/test_transport_profile.py.)"""

from __future__ import annotations

import subprocess
import sys

from scara_ros.shm import remove_stale_segments

HOLD = """
import fcntl, sys, time
f = open(sys.argv[1], "rb")
fcntl.flock(f, fcntl.LOCK_EX)
print("locked", flush=True)
time.sleep(60)
"""


def _segment(d, name: str, size: int = 4096) -> None:
    (d / name).write_bytes(bytes(size))
    (d / f"{name}_el").write_bytes(b"")


def test_only_segments_without_a_living_holder_are_removed(tmp_path):
    live, dead = "fastrtps_0123456789abcdef", "fastrtps_fedcba9876543210"
    _segment(tmp_path, live)
    _segment(tmp_path, dead, 8192)
    for other in ("fastrtps_port7411", "fastrtps_port7411_el", "fastrtps_0123_el", "sem.fastrtps_port7411_mutex"):
        (tmp_path / other).write_bytes(b"x")
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / f"{live}_el")], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        n, freed = remove_stale_segments(tmp_path)
        assert n == 1 and freed >= 8192  # the blocks the file takes
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted([live, f"{live}_el", "fastrtps_port7411", "fastrtps_port7411_el", "fastrtps_0123_el",
                               "sem.fastrtps_port7411_mutex"])
    finally:
        holder.kill()
        holder.wait(timeout=10)
    n, freed = remove_stale_segments(tmp_path)           # its holder is gone now
    assert n == 1 and freed >= 4096
    assert not (tmp_path / live).exists() and not (tmp_path / f"{live}_el").exists()


def test_a_missing_directory_is_nothing_to_remove(tmp_path):
    assert remove_stale_segments(tmp_path / "none") == (0, 0)
