"""summary.json (docs/interfaces.md, "summary.json"), checked against the bag read independently of
``scara_design.summary``: rosbags' own typestore, the robot file's raw numbers (paper units), and a
hand-computed following-error case for ``max_following_error_pulses``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from scara_common import msgfields as wire
from scara_common import records as c
from scara_common.params import AXES, load_robot
from scara_common.records import Sensors, Setpoint
from scara_common.timebase import TICK_NS
from scara_design.summary import summarize, summarize_run
from scara_engine.inprocess import run_inprocess
from scara_record.bag import BagWriter

JOB = Path(__file__).parent / "data" / "ros_short.yaml"
STOP = 600
DISPLAY = np.array([180 / math.pi, 180 / math.pi, 1e3, 180 / math.pi])   # rad -> deg, Z m -> mm
KGF_CM = 9.80665e-2                                                       # N m per kgf cm


def _joint_states(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """topic -> [(log ns, sensor_msgs/JointState)] of the joint-state-typed topics, rosbags' own decoder."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with Reader(bag) as r:
        conns = [x for x in r.connections if x.msgtype == "sensor_msgs/msg/JointState"]
        for conn, t, raw in r.messages(connections=conns):
            out.setdefault(conn.topic, []).append((t, ts.deserialize_cdr(raw, conn.msgtype)))
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    res = run_inprocess(JOB, out_dir=tmp_path_factory.mktemp("summary"), progress=False, end_tick=STOP)
    summarize_run(res)
    return res, json.loads((res.run_dir / "summary.json").read_text())


def test_final_joint_error_and_peak_speed_from_the_bag(run):
    res, s = run
    msgs = _joint_states(res.bag)
    q_final = np.array(msgs[c.TOPIC_JOINT_STATES][-1][1].position)
    q_target = np.array(msgs[c.TOPIC_DESIRED][-1][1].position)
    want = (q_target - q_final) * DISPLAY
    assert np.abs(want).max() > 1e-3          # mid-move (STOP): a real error, not zeros
    assert [s["final_joint_error"][a] for a in AXES] == pytest.approx(list(want), rel=1e-12, abs=1e-12)
    qd = np.array([m.velocity for _, m in msgs[c.TOPIC_JOINT_STATES]])
    peak = np.abs(qd).max(axis=0) * DISPLAY
    assert peak[[0, 1]].min() > 1.0           # A and B move in ros_short
    assert [s["peak_joint_speed"][a] for a in AXES] == pytest.approx(list(peak), rel=1e-12)
    tau = np.array([m.effort for _, m in msgs[c.TOPIC_MOTOR_STATES]])
    assert [s["peak_motor_torque_nm"][a] for a in AXES] == pytest.approx(list(np.abs(tau).max(axis=0)), rel=1e-12)
    assert [s["rms_motor_torque_nm"][a] for a in AXES] == pytest.approx(list(np.sqrt((tau**2).mean(axis=0))),
                                                                       rel=1e-12)
    assert s["end_tick"] == STOP and s["sim_time_s"] == pytest.approx(STOP * TICK_NS * 1e-9)


def test_rated_motor_torque_is_table_3(run):
    res, s = run
    raw = yaml.safe_load(Path(s["robot_file"]).read_text())
    table3 = raw["table3_motors"]["rated_torque_kgfcm"]
    assert [s["rated_motor_torque_nm"][a] for a in AXES] == pytest.approx([v * KGF_CM for v in table3], rel=1e-12)


def _fe_bag(run_dir: Path) -> None:
    """Two 8-tick-grid periods of hand-chosen setpoints and encoder counts (expected values in the test)."""
    p = load_robot()
    z_rad_per_count = 2 * math.pi / (p.motors[2].counts_per_rev * p.motors[2].gear_ratio)
    q_des0 = (0.0, 0.0, 3 * z_rad_per_count, 0.0)       # S_-1 = (0, 0, 3, 0) counts
    s0 = (105, -105, 53, 0)
    a = [10 * (j + 1) for j in range(9)] + [105]         # A tracks 10 (j + 1), then the setpoint
    b = [-10 * (j + 1) for j in range(9)] + [-105]
    z = [0] + [3 + 5 * (j + 1) for j in range(1, 10)]   # exact after j = 0
    run_dir.mkdir(parents=True)
    with BagWriter(run_dir / "bag") as bw:
        for tick, sp_counts in ((0, s0), (80, s0)):
            sp = Setpoint(tick, sp_counts, 0.0, q_des0, (0.0,) * 4)
            bw.write(wire.encode_setpoint(sp))
            bw.write(wire.encode_desired(sp))
        for k in range(160):
            j = (k % 80) // 8
            if k < 80:
                counts = (a[j], b[j], z[j], 0) if k % 8 == 0 else (1000, -1000, 1000, 1000)   # off-grid: unused
            else:
                counts = s0 if k % 8 == 0 else (1000, -1000, 1000, 1000)
            bw.write(wire.encode_sensors(Sensors(k, counts, (0, 0, 0, 0))))


def test_max_following_error_pulses_hand_computed(tmp_path):
    """r_j = S_{n-1} + round_half_away((j + 1) (S_n - S_{n-1}) / 10) at the axis samples k = 8 j only.

    Period 0 (S_-1 = (0, 0, 3, 0) from the first desired state, S_0 = (105, -105, 53, 0)):
    A: r = 11, 21, 32, 42, 53, 63, 74, 84, 95, 105 against counts 10, 20, ..., 90, 105: |e| max 5 at
    j = 8 (94.5 rounds away to 95; to even or toward zero it would be 4). B: the mirror image, 5.
    Z: r_0 = 3 + 5 = 8 against counts 0: 8 (S_-1 taken from the first sensor sample would give 5);
    exact afterwards. Period 1 (S_1 = S_0, counts = S_0): 0. Off-grid samples (1000) are not axis
    samples. W: 0.
    """
    _fe_bag(tmp_path / "run")
    s = summarize(tmp_path / "run", "inprocess", None, 1.0, params=load_robot())
    assert s["max_following_error_pulses"] == {"A": 5, "B": 5, "Z": 8, "W": 0}
