"""Bad input to the loaders: every outcome is a valid result or a documented error, never another exception.

Job files go through ``scara_main.job.load_job`` and ``scara_main.planner.Plan`` (documented errors:
JobError and its subclass PlanError, which name file, field and reason); robot files through
``scara_common.params.load_robot`` (ParameterError naming file, key and reason).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scara_common.params import DEFAULT_PATH, ParameterError, RobotParams, load_robot
from scara_main.job import Job, JobError, load_job
from scara_main.planner import Plan, PlanError

ROOT = Path(__file__).resolve().parents[1]
JOBS = ROOT / "ros2_ws/src/scara_main/scara_main/jobs"
FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

PARAMS = load_robot()
VALID_JOB = {
    "job": "fuzz",
    "robot": None,
    "points": {
        "home": {"joints": [0.0, 0.0, 0.0, 0.0]},
        "p1": {"joints": [60.0, -30.0, 20.0, -40.0]},
        "q1": {"xyz": [400.0, 100.0, -120.0, 30.0], "elbow": "left"},
        "q2": {"xyz": [450.0, 0.0, -120.0, 0.0], "elbow": "left"},
        "q3": {"xyz": [400.0, -100.0, -120.0, 0.0], "elbow": "left"},
    },
    "start": "home",
    "motions": [
        {"type": "ptp", "to": "p1", "speed": 100, "accel": 100, "payload": 2.0, "dwell": 0.1},
        {"type": "lin", "to": "q1", "speed": 10},
        {"type": "circ", "via": "q2", "to": "q3", "speed": 20},
    ],
    "settle": 0.1,
}
DEFAULT_ROBOT = yaml.safe_load(DEFAULT_PATH.read_text())

# values a mutation puts anywhere: wrong types, non-finite, huge, negative, unknown names
BAD_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308]),
    st.text(max_size=8), st.sampled_from(["nowhere", "home", "1:0", "1:-5", "abc", "1e3", "ptp", "left", ""]),
)
BAD_VALUES = st.one_of(BAD_SCALARS, st.lists(BAD_SCALARS, max_size=5), st.dictionaries(st.text(max_size=5),
                                                                                          BAD_SCALARS, max_size=3))
YAML_DATA = st.recursive(BAD_SCALARS, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c,
                                                                                          max_size=4), max_leaves=12)


def _paths(d, prefix=()):
    """Every key/index path into a nested dict/list structure."""
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated(draw, base):
    """``base`` with 1-3 mutations: delete a key/item, replace a value, or add an unknown key."""
    d = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(d)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        op = draw(st.sampled_from(["delete", "replace", "replace", "unknown_key"]))
        if op == "delete":
            del parent[path[-1]]
        elif op == "replace":
            parent[path[-1]] = draw(BAD_VALUES)
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(BAD_VALUES)
    return d


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _check_job_outcome(path: Path) -> None:
    try:
        job = load_job(path, PARAMS)
    except JobError as exc:
        assert str(path) in str(exc) and exc.field and exc.reason
        return
    assert isinstance(job, Job)
    try:
        plan = Plan(PARAMS, job)
    except PlanError as exc:
        assert str(path) in str(exc) and exc.field and exc.reason
        return
    assert math.isfinite(plan.duration_s) and plan.duration_ticks >= 0


def _write(tmp_path: Path, text: str, name: str = "job.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- job files


def test_valid_base_job_plans(tmp_path):
    job = load_job(_write(tmp_path, _dump(VALID_JOB)), PARAMS)
    assert Plan(PARAMS, job).duration_ticks > 0


@FUZZ
@given(text=st.text(max_size=200))
def test_random_text_job(tmp_path, text):
    _check_job_outcome(_write(tmp_path, text))


@FUZZ
@given(data=YAML_DATA)
def test_random_structure_job(tmp_path, data):
    _check_job_outcome(_write(tmp_path, _dump(data)))


@FUZZ
@given(data=mutated(VALID_JOB))
def test_mutated_job(tmp_path, data):
    _check_job_outcome(_write(tmp_path, _dump(data)))


@FUZZ
@given(a=st.floats(-400, 400), b=st.floats(-400, 400), z=st.floats(-50, 200), w=st.floats(-400, 400),
       speed=st.floats(-10, 200), accel=st.floats(-10, 200), kind=st.sampled_from(["ptp", "lin", "circ"]))
def test_numeric_job(tmp_path, a, b, z, w, speed, accel, kind):
    """Numbers of the right type anywhere in range and beyond (limits, reachability, singular paths)."""
    d = copy.deepcopy(VALID_JOB)
    d["points"]["p1"] = {"joints": [a, b, z, w]}
    d["motions"] = [{"type": kind, "to": "p1", "speed": speed, "accel": accel}]
    if kind == "circ":
        d["motions"][0]["via"] = "q2"
    _check_job_outcome(_write(tmp_path, _dump(d)))


@FUZZ
@given(data=mutated(VALID_JOB), robot=st.sampled_from(["missing.yaml", "robot.yaml", "."]))
def test_job_robot_reference(tmp_path, data, robot):
    """A job's own ``robot:`` file, absent or broken, is a JobError too (load_job without params)."""
    (tmp_path / "robot.yaml").write_text("assumed: [1, 2\n")
    data = dict(data) if isinstance(data, dict) else {}
    data["robot"] = robot
    path = _write(tmp_path, _dump(data))
    try:
        load_job(path)
    except JobError as exc:
        assert exc.field and exc.reason
    else:  # pragma: no cover - every robot given here is invalid
        pytest.fail("a broken robot file must be refused")


# --------------------------------------------------------------------------- robot files


def _check_robot_outcome(path: Path) -> None:
    try:
        p = load_robot(path)
    except ParameterError as exc:
        assert str(path) in str(exc) and exc.key and exc.reason
        return
    assert isinstance(p, RobotParams) and p.protection is not None


@FUZZ
@given(data=mutated(DEFAULT_ROBOT))
def test_mutated_robot_file(tmp_path, data):
    _check_robot_outcome(_write(tmp_path, _dump(data), "robot.yaml"))


@FUZZ
@given(text=st.text(max_size=200))
def test_random_text_robot_file(tmp_path, text):
    _check_robot_outcome(_write(tmp_path, text, "robot.yaml"))


@FUZZ
@given(data=YAML_DATA)
def test_random_structure_robot_file(tmp_path, data):
    _check_robot_outcome(_write(tmp_path, _dump(data), "robot.yaml"))


@FUZZ
@given(section=st.sampled_from(sorted(k for k, v in DEFAULT_ROBOT.items() if isinstance(v, dict))),
       factor=st.sampled_from([0.0, -1.0, 1e-300, 1e300, math.nan, 3.0, 0.5]))
def test_scaled_robot_section(tmp_path, section, factor):
    """Every number of one section scaled: zero, negative, denormal, huge, NaN."""
    d = copy.deepcopy(DEFAULT_ROBOT)

    def scale(v):
        if isinstance(v, bool):
            return v
        if isinstance(v, int):
            return int(v * factor) if math.isfinite(v * factor) and abs(v * factor) < 1e18 else v * factor
        if isinstance(v, float):
            return v * factor
        if isinstance(v, list):
            return [scale(x) for x in v]
        if isinstance(v, dict):
            return {k: scale(x) for k, x in v.items()}
        return v

    d[section] = scale(d[section])
    _check_robot_outcome(_write(tmp_path, _dump(d), "robot.yaml"))
