"""The drive boundary (docs/interfaces.md, "Hardware drivers"): a hardware drive replaces servo and plant.

- the composed servo+plant is the emulated drive behind the same topics (scara_common.graph.DRIVE);
- the launcher's counts, process set and stall diagnosis of a run against a drive; the CLI's checks;
- summary.json and the report degrade, naming what is missing, on a bag with only a drive's topics;
- the driver template of docs/interfaces.md is tests/drive_driver_from_docs.py's, verbatim;
- (ROS) ``scripts/simulate --engine ros --external-drive`` runs the controllers against that driver, and
  the composed servo+plant started by hand as the external drive records the in-process bag.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from scara_bringup import cli
from scara_bringup.boundary import boundary_info
from scara_bringup.launcher import (
    DomainLock,
    expected_counts,
    process_groups,
    ros_env,
    run_ros,
    stalled_node,
    start_process,
)
from scara_common import records as c
from scara_common import schedule
from scara_common.graph import DRIVE, DRIVE_GRAPH, DRIVE_OPTIONAL, DRIVE_REPLACES, PLANT, SERVO
from scara_common.kinematics import counts_to_joint, joint_to_counts
from scara_common.params import AXES, load_robot
from scara_design.report import write_report
from scara_design.summary import OPTIONAL, REQUIRED, summarize
from scara_engine.inprocess import run_inprocess
from scara_main.controller import from_job_file
from scara_record.bag import BagWriter
from scara_record.cdr import deserialize

HERE = Path(__file__).parent
ROOT = HERE.parent
JOB = HERE / "data" / "ros_short.yaml"
DRIVER = HERE / "drive_driver_from_docs.py"
DOC = ROOT / "docs" / "interfaces.md"
STOP = 600
#: what a drive at the boundary publishes in the degraded bag below: the controllers' topics + its own
DRIVE_TOPICS = (c.TOPIC_ENCODER, c.TOPIC_CLOCK, c.TOPIC_SETPOINT, c.TOPIC_PAYLOAD, c.TOPIC_DESIRED,
                c.TOPIC_SPEED_COMMAND, c.TOPIC_DIAGNOSTICS)


# ------------------------------------------------------------------ the boundary itself


def test_composed_servo_plant_is_the_emulated_drive():
    """servo+plant reads from outside exactly the drive's input (+ the payload, information for a
    drive) and publishes the drive's outputs on the same grids."""
    internal = {o.topic for s in (SERVO, PLANT) for o in s.outputs}
    external = {i.topic for s in (SERVO, PLANT) for i in s.inputs} - internal
    assert external == {i.topic for i in DRIVE.inputs} | {c.TOPIC_PAYLOAD}
    periods = {o.topic: o.period for s in (SERVO, PLANT) for o in s.outputs}
    assert {o.topic: o.period for o in DRIVE.outputs} == {t: periods[t] for t in (c.TOPIC_ENCODER, c.TOPIC_CLOCK)}
    speed = SERVO.input("speed_command")
    assert (DRIVE.input("speed_command").topic, DRIVE.input("speed_command").hold) == (speed.topic, speed.hold)
    assert set(DRIVE_OPTIONAL) <= internal and DRIVE_REPLACES == ("servo", "plant")


def test_launcher_plan_of_a_drive_run():
    want = expected_counts(STOP, STOP)
    drive = expected_counts(STOP, STOP, external_drive=True)
    # the controllers' topics as in the full graph; the drive's encoder and clock; nothing of servo/plant
    for t in (c.TOPIC_SETPOINT, c.TOPIC_PAYLOAD, c.TOPIC_DESIRED, c.TOPIC_SPEED_COMMAND, c.TOPIC_ENCODER,
              c.TOPIC_CLOCK):
        assert drive[t] == want[t], t
    assert set(drive) == set(DRIVE_TOPICS)
    assert drive[c.TOPIC_DIAGNOSTICS] == len(schedule.diagnostics_ticks(DRIVE_GRAPH[1], STOP)) + len(
        schedule.diagnostics_ticks(DRIVE_GRAPH[2], STOP))
    assert process_groups([], external_drive=True) == {"main": ("main",), "axis": ("axis",)}
    assert process_groups([("main", "axis")], external_drive=True) == {"main+axis": ("main", "axis")}
    with pytest.raises(ValueError, match="external"):
        process_groups([("servo", "plant")], external_drive=True)
    with pytest.raises(ValueError, match="exclude"):
        process_groups([], external_drive=True, external_plant=True)
    # stall diagnosis names the drive: no encoder at all, then a command it has but no next sample
    assert stalled_node({}, DRIVE_GRAPH)[0] == "drive"
    last = {c.TOPIC_ENCODER: 16, c.TOPIC_SPEED_COMMAND: 16, c.TOPIC_SETPOINT: 80, c.TOPIC_PAYLOAD: 80}
    assert stalled_node(last, DRIVE_GRAPH) == ("drive", f"has {c.TOPIC_SPEED_COMMAND} 16 but published no "
                                                        f"{c.TOPIC_ENCODER} 24")
    last[c.TOPIC_SPEED_COMMAND] = 8
    assert stalled_node(last, DRIVE_GRAPH)[0] == "axis"


def test_cli_checks_the_drive_flags(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    out = tmp_path / "x"
    cases = [
        (["--engine", "ros", "--external-drive"], "--external-drive: set ROS_DOMAIN_ID"),
        (["--engine", "inprocess", "--external-drive"], "--external-drive: only with --engine ros"),
        (["--engine", "ros", "--external-drive", "--external-plant"], "give one"),
    ]
    for args, msg in cases:
        assert cli.main([str(JOB), "--out", str(out), *args]) == 2
        assert msg in capsys.readouterr().err
    monkeypatch.setenv("ROS_DOMAIN_ID", "77")
    args = ["--engine", "ros", "--external-drive", "--compose", "servo,plant"]
    assert cli.main([str(JOB), "--out", str(out), *args]) == 2
    assert "--compose: compose: ['plant', 'servo'] external" in capsys.readouterr().err
    assert not out.exists()


def test_boundary_info_from_the_job():
    params = load_robot()
    _, plan, main = from_job_file(JOB, params)
    info = boundary_info(JOB)
    assert info["stop_tick"] == main.end_tick and info["tick_ns"] == 200_000
    assert info["periods_ticks"] == {"sensors": 1, "encoder": 8, "speed_command": 8, "clock": 5, "setpoint": 80}
    assert info["start"]["joint"] == [float(q) for q in plan.q_start]
    assert tuple(info["start"]["counts"]) == joint_to_counts(params, plan.q_start, rounding="floor")
    d = info["drive"]
    assert d["bus_voltage_V"] == params.drive.bus_voltage_V == 60.0
    assert d["counts_per_rev"] == [4000, 4000, 2000, 2000]
    assert d["speed_command_vmax_V"] == 10.0 and d["current_adc_bits"] == params.drive.current_adc_bits
    r = subprocess.run([sys.executable, "-m", "scara_bringup.boundary", str(JOB), "--stop-tick", "80"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {**info, "stop_tick": 80}


# ------------------------------------------------------------------ summary and report without the emulator


def _drive_only_bag(src: Path, dst_run: Path, keep: tuple[str, ...]) -> None:
    """Copy the messages of ``keep`` from bag ``src`` into ``dst_run/bag``: what a run against a drive holds."""
    with Reader(src) as r:
        types = {conn.topic: conn.msgtype for conn in r.connections if conn.topic in keep}
        with BagWriter(dst_run / "bag", types) as w:
            for conn, t, data in r.messages(connections=[x for x in r.connections if x.topic in keep]):
                w.write_raw(conn.topic, t, bytes(data))


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    res = run_inprocess(JOB, out_dir=tmp_path_factory.mktemp("full"), progress=False, end_tick=STOP)
    return res, summarize(res.run_dir, "inprocess", JOB, 1.0, write=False)


def test_summary_degrades_to_the_encoder(full_run, tmp_path):
    res, full = full_run
    params = load_robot()
    _drive_only_bag(res.bag, tmp_path, DRIVE_TOPICS)
    s = summarize(tmp_path, "ros", JOB, 1.0, params=params)
    assert set(REQUIRED) <= set(s["message_counts"])
    assert s["degraded"] == OPTIONAL                   # each missing topic named with what it costs
    assert s["end_tick"] == STOP // 8 * 8              # the last encoder sample (1.6 ms grid)
    assert s["max_following_error_pulses"] == full["max_following_error_pulses"]   # same axis samples
    for k in ("peak_motor_torque_nm", "rms_motor_torque_nm", "peak_joint_speed"):
        assert all(v is None or v != v for v in s[k].values()), k     # null (NaN) without the topic
    # final errors from the last encoder counts: the joints of those counts
    with Reader(res.bag) as r:
        enc = [deserialize(d, x.msgtype) for x, _, d in r.messages() if x.topic == c.TOPIC_ENCODER][-1]
        des = [deserialize(d, x.msgtype) for x, _, d in r.messages() if x.topic == c.TOPIC_DESIRED][-1]
    q = counts_to_joint(params, [int(v) for v in enc.position])
    want = (np.array(des.position) - q) * np.array([180 / np.pi, 180 / np.pi, 1e3, 180 / np.pi])
    assert [s["final_joint_error"][a] for a in AXES] == pytest.approx(list(want), abs=1e-9)
    assert abs(s["final_tcp_error_mm"] - full["final_tcp_error_mm"]) < 0.05   # a count or two from the truth
    assert "degraded" not in full                       # a complete graph run: no key


def test_report_of_a_drive_only_bag_says_what_is_missing(full_run, tmp_path):
    res, _ = full_run
    _drive_only_bag(res.bag, tmp_path, DRIVE_TOPICS)
    summarize(tmp_path, "ros", JOB, 1.0)
    page = write_report(tmp_path).read_text()
    assert "Degraded: topics missing from the bag" in page
    for topic in OPTIONAL:
        assert f"<b>{topic}</b> missing" in page
    assert f"from {c.TOPIC_ENCODER} counts" in page
    assert (tmp_path / "report" / "joint_position.png").is_file()


# ------------------------------------------------------------------ the template


def _template(text: str) -> str:
    m = re.search(r"# --- template: begin\n(.*?)# --- template: end\n", text, re.S)
    assert m, "template markers missing"
    return m.group(1)


def test_docs_template_is_the_tested_driver():
    """docs/interfaces.md's driver template equals the template part of tests/drive_driver_from_docs.py,
    which imports nothing of this project."""
    doc = _template(DOC.read_text())
    drv = DRIVER.read_text()
    assert doc == _template(drv)
    imports = re.findall(r"^(?:from|import) (\S+)", drv, re.M)
    assert imports and not [m for m in imports if m.startswith("scara")], imports


# ------------------------------------------------------------------ ROS: the controllers against that driver


@pytest.mark.ros
def test_controllers_drive_the_documented_driver(tmp_path):
    """``scripts/simulate --engine ros --external-drive`` in the driver's domain: main, axis and the recorder
    against tests/drive_driver_from_docs.py (an ideal speed drive); the bag holds the driver's topics on
    their grids, the summary degrades as documented and the job's final position is reached."""
    info = tmp_path / "boundary.json"
    r = subprocess.run([sys.executable, "-m", "scara_bringup.boundary", str(JOB)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    info.write_text(r.stdout)
    stop = json.loads(r.stdout)["stop_tick"]
    probe = DomainLock()
    domain = probe.id
    probe.release()
    log = tmp_path / "driver.log"
    driver = subprocess.Popen([sys.executable, str(DRIVER), str(info)], env=ros_env(domain), stdout=log.open("wb"),
                              stderr=subprocess.STDOUT, start_new_session=True)
    out = tmp_path / "run"
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        sim = subprocess.run([str(ROOT / "scripts" / "simulate"), str(JOB), "--engine", "ros", "--external-drive",
                              "--out", str(out), "--no-progress"], env=env, capture_output=True, text=True,
                             timeout=240)
        assert sim.returncode == 0, sim.stderr[-3000:] + log.read_text()[-2000:]
        assert f"ROS_DOMAIN_ID={domain} " in sim.stderr          # the launcher says where the graph runs
        assert driver.poll() is None, log.read_text()            # the driver is not the launcher's to stop
    finally:
        if driver.poll() is None:
            driver.terminate()
        try:
            driver.wait(timeout=10)
        except subprocess.TimeoutExpired:
            driver.kill()
            driver.wait()
    assert json.loads((out / "boundary.json").read_text())["ros_domain_id"] == domain
    msgs: dict[str, list] = {}
    with Reader(out / "bag") as reader:
        for conn, t, data in reader.messages():
            msgs.setdefault(conn.topic, []).append((t, deserialize(data, conn.msgtype)))
    want = expected_counts(stop, stop, external_drive=True)
    assert {t: len(msgs.get(t, [])) for t in want} == want
    assert [t for t, _ in msgs[c.TOPIC_ENCODER]] == [k * 200_000 for k in range(0, stop + 1, 8)]
    assert [t for t, _ in msgs[c.TOPIC_CLOCK]] == [k * 200_000 for k in range(0, stop + 1, 5)]
    assert len(msgs[c.TOPIC_JOINT_STATES]) == stop // 5 + 1                # the driver's optional joint states
    assert not msgs.get(c.TOPIC_SENSORS) and not msgs.get(c.TOPIC_PWM)     # no servo, no plant of ours
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is False and s["end_tick"] == stop // 8 * 8 and not s["faults"]
    assert set(s["degraded"]) == {c.TOPIC_SENSORS, c.TOPIC_MOTOR_STATES}
    # the job's final position: the last encoder counts within 3 counts of the plan's end, every axis
    params = load_robot()
    _, plan, _ = from_job_file(JOB, params)
    target = joint_to_counts(params, plan.sample(stop * 200_000 * 1e-9)[0], rounding="floor")
    final = [int(x) for x in msgs[c.TOPIC_ENCODER][-1][1].position]
    start = joint_to_counts(params, plan.q_start, rounding="floor")
    assert min(abs(target[i] - start[i]) for i in (0, 1, 3)) > 500          # A, B and W really move
    assert all(abs(final[i] - target[i]) <= 3 for i in range(4)), (final, target)
    assert s["final_tcp_error_mm"] < 0.05
    assert (out / "report" / "index.html").is_file()


@pytest.mark.ros
def test_composed_servo_plant_started_as_the_external_drive_records_the_in_process_bag(tmp_path):
    """The emulated drive behind the drive boundary: servo+plant started by hand (as a vendor starts a
    driver) in domain N, ``run_ros(external_drive=True)`` in N starts main and axis; the bag is the
    in-process engine's, topic by topic, byte for byte."""
    ref = run_inprocess(JOB, out_dir=tmp_path / "inproc", progress=False, end_tick=STOP)
    params = tmp_path / "drive_params.yaml"
    params.write_text(json.dumps({"/scara_servo": {"ros__parameters": {"record": True}},
                                  "/scara_plant": {"ros__parameters": {"record": True, "job": str(JOB.resolve()),
                                                                       "stop_tick": STOP}}}))
    probe = DomainLock()
    domain = probe.id
    probe.release()
    log = tmp_path / "drive.log"
    drive = start_process(("servo", "plant"), params, ros_env(domain), log.open("wb"))
    try:
        r = run_ros(JOB, None, tmp_path / "run", progress=False, stop_tick=STOP, timeout_s=120, domain_id=domain,
                    external_drive=True)
        assert r.returncode == 0, r.message + log.read_text()[-2000:]
        assert set(r.groups) == {"main", "axis"} and drive.poll() is None
    finally:
        if drive.poll() is None:
            drive.send_signal(signal.SIGINT)
        try:
            drive.wait(timeout=10)
        except subprocess.TimeoutExpired:
            drive.kill()
            drive.wait()
    got, want = _by_topic(r.bag), _by_topic(ref.bag)
    assert sorted(got) == sorted(want)
    for topic in want:
        assert got[topic] == want[topic], topic


def _by_topic(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(bag) as r:
        for conn, t, data in r.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    out[c.TOPIC_DIAGNOSTICS] = sorted(out.get(c.TOPIC_DIAGNOSTICS, []))   # nodes publish them independently
    return out
