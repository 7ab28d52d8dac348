"""--external-plant: a driver written from docs/interfaces.md alone replaces the plant.

tests/ros_rigid_driver.py (a rigid single-inertia DC motor per axis, no scara_plant import)
publishes /scara/sensors and /clock and obeys /scara/pwm; the unchanged controllers run the
short job against it through run_ros(external_plant=True).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import DomainLock, expected_counts, ros_env, run_ros
from scara_common import records as c
from scara_common.kinematics import joint_to_counts
from scara_common.timebase import TICK_NS
from scara_main.controller import from_job_file
from scara_record.cdr import deserialize

pytestmark = pytest.mark.ros

HERE = Path(__file__).parent
JOB = HERE / "data" / "ros_short.yaml"


def test_controllers_drive_an_independent_plant(tmp_path):
    params, plan, main = from_job_file(JOB)
    stop = main.end_tick
    lock = DomainLock()
    domain = lock.id
    lock.release()
    driver = subprocess.Popen([sys.executable, str(HERE / "ros_rigid_driver.py"), str(stop),
                               *(repr(float(q)) for q in plan.q_start)],
                              env=ros_env(domain), stdout=(tmp_path / "driver.log").open("wb"),
                              stderr=subprocess.STDOUT, start_new_session=True)
    try:
        r = run_ros(JOB, None, tmp_path / "run", external_plant=True, progress=False, domain_id=domain,
                    timeout_s=90)
        assert r.returncode == 0, r.message
        assert driver.poll() is None, (tmp_path / "driver.log").read_text()   # the driver was not stopped by us
    finally:
        if driver.poll() is None:
            driver.terminate()
        try:
            driver.wait(timeout=10)
        except subprocess.TimeoutExpired:
            driver.kill()
            driver.wait()
    msgs: dict[str, list] = {}
    with Reader(r.bag) as reader:
        for conn, t, data in reader.messages():
            msgs.setdefault(conn.topic, []).append((t, deserialize(data, conn.msgtype)))
    want = expected_counts(stop, stop, external_plant=True)
    assert {t: len(msgs.get(t, [])) for t in want} == want
    assert [t for t, _ in msgs[c.TOPIC_PWM]] == [k * TICK_NS for k in range(stop + 1)]
    # the robot went where the job says: final encoder counts near the target of A, B, W
    start = joint_to_counts(params, plan.q_start)
    target = joint_to_counts(params, plan.sample(stop * TICK_NS * 1e-9)[0])
    final = [int(x) for x in msgs[c.TOPIC_SENSORS][-1][1].position]
    for i in (0, 1, 3):
        move = target[i] - start[i]
        assert abs(move) > 500
        assert abs(final[i] - target[i]) < 0.05 * abs(move), (i, start[i], target[i], final[i])
