"""Job files (scara_main.job) and teach mode (scara_main.teach CLI)."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest
import yaml
from scara_common.kinematics import forward_kinematics
from scara_common.params import load_robot
from scara_main.job import JobError, load_job

ROOT = Path(__file__).resolve().parents[1]
JOBS = ROOT / "ros2_ws/src/scara_main/scara_main/jobs"
PY = ROOT / ".venv/bin/python"

BASE = """\
job: base
robot: null
points:
  home: {joints: [0, 0, 0, 0]}
  p1: {joints: [100, 20, 30, -40]}
  q1: {xyz: [400, 100, -120, 30], elbow: left}
  q2:
    xyz: [450, 0, -120, 0]
start: home
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 2, dwell: 0.2}
  - {type: lin, to: q1, speed: 10}
  - type: circ
    via: q2
    to: q1
    speed: 30
settle: 0.5
"""


@pytest.fixture(scope="module")
def params():
    return load_robot()


def _write(tmp_path, text, name="job.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_valid_file_loads(params, tmp_path):
    job = load_job(_write(tmp_path, BASE), params)
    assert job.name == "base" and job.start == "home" and job.settle_s == 0.5
    assert list(job.points) == ["home", "p1", "q1", "q2"]
    p1 = job.points["p1"]
    assert p1.q == pytest.approx((math.radians(100), math.radians(20), 0.030, math.radians(-40)))
    q1 = job.points["q1"]
    assert q1.elbow == -1 and q1.taught == "xyz"
    x, y, z, phi = forward_kinematics(params, q1.q)
    assert (x, y, z, phi) == pytest.approx((0.4, 0.1, -0.12, math.radians(30)), abs=1e-12)
    assert job.points["q2"].elbow == 1            # default elbow: right (theta2 > 0)
    m0, m1, m2 = job.motions
    assert (m0.type, m0.speed_pct, m0.accel_pct, m0.payload_kg, m0.dwell_s, m0.line) == ("ptp", 100, 100, 2, 0.2, 11)
    assert (m1.accel_pct, m1.payload_kg, m1.dwell_s) == (100.0, 2.0, 0.0)   # defaults; payload is kept
    assert m2.via == "q2" and m2.line == 13


def test_shipped_jobs_load(params):
    for name in ("fig7", "fig8", "lin_circ"):
        job = load_job(JOBS / f"{name}.yaml")
        assert job.name == name and job.motions


# (replace old -> new in BASE, expected line, expected field, reason fragment)
BAD = [
    ("settle: 0.5", "settle: 0.5\nbogus: 1", 18, "bogus", "unknown key"),
    ("start: home\n", "", 1, "start", "missing"),
    ("to: q1, speed: 10", "to: nowhere, speed: 10", 12, "motions[1].to", "unknown point 'nowhere'"),
    ("speed: 100, accel", "speed: 0, accel", 11, "motions[0].speed", "(0, 100]"),
    ("speed: 10}", "speed: 150}", 12, "motions[1].speed", "(0, 100]"),
    ("accel: 100", "accel: -5", 11, "motions[0].accel", "(0, 100]"),
    ("payload: 2", "payload: 5", 11, "motions[0].payload", "[0, 4] kg"),
    ("[100, 20, 30, -40]", "[.nan, 20, 30, -40]", 5, "points.p1.joints[0]", "finite"),
    ("[100, 20, 30, -40]", "[130, 20, 30, -40]", 5, "points.p1.joints", "joint_a = 130 deg is outside its limit"),
    ("[100, 20, 30, -40]", "[100, 20, 160, -40]", 5, "points.p1.joints", "joint_z = 160 mm is outside"),
    ("[400, 100, -120, 30]", "[700, 100, -120, 30]", 6, "points.q1.xyz", "unreachable"),
    ("    xyz: [450, 0, -120, 0]", "    xyz: [450, 0, -120]", 8, "points.q2.xyz", "list of 4 numbers"),
    ("elbow: left", "elbow: up", 6, "points.q1.elbow", "'right' or 'left'"),
    ("{type: lin, to: q1, speed: 10}", "{type: lin, to: q1, sped: 10}", 12, "motions[1].sped", "unknown key"),
    ("{type: lin, to: q1, speed: 10}", "{type: lin, to: q1}", 12, "motions[1].speed", "missing"),
    ("{type: lin, to: q1, speed: 10}", "{type: jump, to: q1, speed: 10}", 12, "motions[1].type", "ptp, lin, circ"),
    ("{type: lin, to: q1, speed: 10}", "{type: lin, via: q2, to: q1, speed: 10}", 12, "motions[1].via",
     "only a circ"),
    ("    via: q2\n", "", 13, "motions[2].via", "missing"),
    ("dwell: 0.2", "dwell: -1", 11, "motions[0].dwell", ">= 0"),
    ("settle: 0.5", "settle: .inf", 17, "settle", "finite"),
    ("start: home", "start: p9", 9, "start", "unknown point 'p9'"),
    ("  q2:\n", "  p1: {joints: [0, 0, 0, 0]}\n  q2:\n", 7, "points.p1", "duplicate key"),
    ("{joints: [0, 0, 0, 0]}", "{joints: [0, 0, 0, 0], xyz: [1, 2, 3, 4]}", 4, "points.home", "exactly one of"),
    ("speed: 30\n", "speed: [30\n", 17, "<yaml>", "not valid YAML"),
]


@pytest.mark.parametrize("old,new,line,field,reason", BAD, ids=[b[3] + ":" + b[4][:12] for b in BAD])
def test_malformed_file_names_file_line_field(params, tmp_path, old, new, line, field, reason):
    assert old in BASE
    path = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(JobError) as exc:
        load_job(path, params)
    err = exc.value
    assert err.field == field
    assert err.line == line, str(err)
    assert reason in err.reason
    assert str(err).startswith(f"{path}:{line}: {field}: ")


def test_not_a_mapping_and_missing_file(params, tmp_path):
    with pytest.raises(JobError, match="must be a mapping"):
        load_job(_write(tmp_path, "- 1\n- 2\n"), params)
    with pytest.raises(JobError, match="cannot read"):
        load_job(tmp_path / "nope.yaml", params)
    with pytest.raises(JobError, match="robot file is invalid"):
        load_job(_write(tmp_path, BASE.replace("robot: null", "robot: missing_robot.yaml")))


# --------------------------------------------------------------------------- teach CLI


def _teach(*args):
    return subprocess.run([str(PY), "-m", "scara_main.teach", *map(str, args)], capture_output=True, text=True,
                          timeout=60)


def test_teach_adds_replaces_and_refuses(params, tmp_path):
    path = _write(tmp_path, BASE)
    r = _teach(path, "p7", "--xyz", 420, -80, -100, 15, "--elbow", "left")
    assert r.returncode == 0, r.stderr
    job = load_job(path, params)
    assert list(job.points) == ["home", "p1", "q1", "q2", "p7"]
    x, y, z, phi = forward_kinematics(params, job.points["p7"].q)
    assert (x, y, z, phi) == pytest.approx((0.42, -0.08, -0.1, math.radians(15)), abs=1e-12)
    assert job.points["p7"].elbow == -1
    assert len(job.motions) == 3 and job.motions[0].payload_kg == 2.0 and job.settle_s == 0.5

    # replace p1 in place with joints
    r = _teach(path, "p1", "--joints", -10, 45, 75, 120)
    assert r.returncode == 0, r.stderr
    job = load_job(path, params)
    assert list(job.points) == ["home", "p1", "q1", "q2", "p7"]
    assert job.points["p1"].q == pytest.approx((math.radians(-10), math.radians(45), 0.075, math.radians(120)))
    assert yaml.safe_load(path.read_text())["motions"][2] == {"type": "circ", "via": "q2", "to": "q1", "speed": 30}

    before = path.read_bytes()
    for bad in (["far", "--xyz", 700, 0, -100, 0], ["p1", "--joints", 0, 0, 200, 0], ["p1", "--joints", 0, "nan", 0, 0],
                ["1bad", "--joints", 0, 0, 0, 0], ["p1", "--joints", 0, 0, 0, 0, "--elbow", "left"]):
        r = _teach(path, *bad)
        assert r.returncode == 2, (bad, r.stdout, r.stderr)
        assert "error" in r.stderr
        assert path.read_bytes() == before          # untouched on error
    r = _teach(path, "far", "--xyz", 700, 0, -100, 0)
    assert "unreachable" in r.stderr and "points.far.xyz" in r.stderr


def test_teach_creates_new_job(params, tmp_path):
    path = tmp_path / "new_job.yaml"
    r = _teach(path, "home", "--joints", 0, 90, 0, 0)
    assert r.returncode == 0, r.stderr
    job = load_job(path, params)
    assert job.name == "new_job" and job.start == "home" and job.motions == ()


def test_teach_wrapper_script(tmp_path):
    path = _write(tmp_path, BASE)
    r = subprocess.run([str(ROOT / "scripts/teach"), str(path), "w", "--joints", "1", "2", "3", "4"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert yaml.safe_load(path.read_text())["points"]["w"] == {"joints": [1.0, 2.0, 3.0, 4.0]}
    r = subprocess.run([str(ROOT / "scripts/teach"), str(path), "w", "--xyz", "0", "0", "0", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unreachable" in r.stderr
