"""Suite-wide rules: a test that starts a ROS 2 node carries ``@pytest.mark.ros``; child processes run
with this process's numpy CPU features.

``-m "not ros"`` must deselect every test that starts nodes (README). For each test without the
marker the node guard (``tests/nodeguard``) is on, in this process and, through ``PYTHONPATH``
and ``sitecustomize``, in every Python process the test starts (launcher, scripts, their nodes):
creating an rclpy node there fails the test, naming the node and the command that created it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

# hypothesis profiles: the default one is the CI size; `pytest --hypothesis-profile=long` (hypothesis'
# pytest plugin) for a long local fuzzing run (tests/test_fuzz_cli.py takes its example counts from it)
settings.register_profile("long", max_examples=2000, deadline=None)

GUARD_DIR = Path(__file__).resolve().parent / "nodeguard"
sys.path.insert(0, str(GUARD_DIR))
import scara_node_guard  # noqa: E402

scara_node_guard.install()

# Tests compare runs of scripts/* (which source scripts/env.sh) with runs in this process: both must
# use the same numpy code paths. env.sh keeps NPY_DISABLE_CPU_FEATURES when it is set, even empty,
# so a suite started without scripts/test (not pinned) gives unpinned children too.
os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "")


@pytest.fixture(autouse=True)
def _nodes_need_the_ros_marker(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
                               monkeypatch: pytest.MonkeyPatch):
    if request.node.get_closest_marker("ros") is not None:
        yield
        return
    reports = tmp_path_factory.mktemp("nodeguard")
    monkeypatch.setenv(scara_node_guard.ENV, str(reports))
    path = os.environ.get("PYTHONPATH", "")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(GUARD_DIR), path) if p))
    yield
    started = sorted(reports.iterdir())
    if started:
        lines = [f"{p.stem}: {p.read_text().strip()}" for p in started]
        pytest.fail("this test starts ROS 2 nodes but is not marked @pytest.mark.ros:\n  " + "\n  ".join(lines),
                    pytrace=False)
