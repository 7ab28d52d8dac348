"""QoS profiles of the contract (docs/interfaces.md) and the Fast DDS profile of the nodes."""

from __future__ import annotations

import os
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["CONTROL", "LATCHED", "FASTDDS_PROFILE", "PROFILE_ENV", "use_transport_profile"]

#: the Fast DDS XML profile of the nodes (its comments say why: reliable recovery within ms)
FASTDDS_PROFILE = Path(__file__).with_name("fastdds.xml")
PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"


def use_transport_profile() -> str:
    """Point Fast DDS at :data:`FASTDDS_PROFILE` unless the user chose a profile file; call before
    ``rclpy.init`` (Fast DDS reads it when the first participant is created). The file in use."""
    return os.environ.setdefault(PROFILE_ENV, str(FASTDDS_PROFILE))

# Control path and every recorded topic: reliable, keep-all, volatile. The lockstep bounds
# every queue (a publisher is at most one main period ahead of its slowest reader).
CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# /robot_description: the last value is kept for late joiners.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
