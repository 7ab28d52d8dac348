"""Fast DDS shared-memory segments that dead processes left behind: found and removed.

Fast DDS's shared-memory transport keeps one segment per participant in ``/dev/shm``
(``fastrtps_<16 hex digits>``, the profile's ``segment_size``: scara_ros/fastdds.xml), written in
full when it is created, and a lock file ``<segment>_el`` its owner holds (``flock``) while it
lives. A process that is killed (SIGKILL, a crash) leaves both behind and Fast DDS does not remove
them (its ``fastdds shm clean`` does; that tool does not come with the wheels), so every killed
node would keep its segment's memory until the machine restarts. A segment whose lock file nobody
holds is such a leftover: :func:`remove_stale_segments` takes the lock and removes both files. The
port files (``fastrtps_port<N>``) are shared by the participants of a domain and reused by Fast
DDS; they are left alone. The launcher calls it before and after every run (scara_bringup.launcher).
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

__all__ = ["SHM_DIR", "remove_stale_segments"]

SHM_DIR = Path("/dev/shm")
_SEGMENT = re.compile(r"fastrtps_[0-9a-f]{16}")


def remove_stale_segments(directory: Path = SHM_DIR) -> tuple[int, int]:
    """Remove the segments of dead Fast DDS participants in ``directory``: (segments, bytes freed).

    A segment is dead when its lock file can be locked; the lock is held while both files go, so an
    owner cannot appear in between (segment names are random and never reused)."""
    try:
        names = os.listdir(directory)
    except OSError:
        return 0, 0
    n = freed = 0
    for name in names:
        if not name.endswith("_el") or not _SEGMENT.fullmatch(name[:-3]):
            continue
        lock = directory / name
        try:
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)        # its owner lives
            continue
        try:
            segment = directory / name[:-3]
            try:
                freed += segment.stat().st_blocks * 512
                segment.unlink()
            except FileNotFoundError:
                pass
            lock.unlink(missing_ok=True)
            n += 1
        except OSError:
            pass                # not ours to remove (permissions): left as it is
        finally:
            os.close(fd)
    return n, freed
