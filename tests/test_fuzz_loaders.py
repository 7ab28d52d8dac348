"""Bad input to the loaders: every outcome is a valid result or a documented error, never another exception.

Job files go through ``scara_main.job.load_job`` and ``scara_main.planner.Plan`` (documented errors:
JobError and its subclass PlanError, which name file, field and reason); robot files through
``scara_common.params.load_robot`` (ParameterError naming file, key and reason).

An accepted input must be a valid one, not merely of the right type: every SI value finite and in
its documented range (docs/jobs.md, the robot file's comments, docs/faults.md), the conversion from
the file's units invertible back to the numbers in the file, the points inside the joint limits at
the tool pose they were taught at, and the plan inside the joint limits and speeds.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scara_common import inputfile, timebase
from scara_common.kinematics import check_joint_limits, forward_kinematics
from scara_common.params import (
    DEFAULT_PATH,
    KGF_CM_TO_NM,
    RPM_TO_RAD_S,
    V_PER_KRPM_TO_V_S_PER_RAD,
    ParameterError,
    RobotParams,
    load_robot,
)
from scara_main.job import MAX_TIME_S, Job, JobError, load_job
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


DEG, MM = math.pi / 180.0, 1e-3
FILE_UNITS = np.array([DEG, DEG, MM, DEG])      # joints in a job file: deg, deg, mm, deg


def _numbers(obj, where: str = "params"):
    """(path, value) of every number in a tree of dataclasses, tuples and dicts."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            yield from _numbers(getattr(obj, f.name), f"{where}.{f.name}")
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{where}[{i}]")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numbers(v, f"{where}.{k}")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield where, obj


def _as_loaded(path: Path):
    """The file's data as the loaders read it (scara_common.inputfile: ``0E0`` or ``1e3`` are numbers,
    where PyYAML alone reads strings)."""
    return inputfile.load(path).data


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-300)


def _check_accepted_robot(p: RobotParams, raw: dict) -> None:
    """What an accepted robot file guarantees: finite SI values in range, converted from the file's numbers."""
    bad = [(k, v) for k, v in _numbers(p) if not math.isfinite(v)]
    assert not bad, f"accepted robot has non-finite values: {bad[:5]}"
    t1, t2, t3, asm = raw["table1_specification"], raw["table2_links"], raw["table3_motors"], raw["assumed"]
    for i, (j, key) in enumerate(zip(p.joints, ("A_deg", "B_deg", "Z_mm", "W_deg"), strict=True)):
        lo, hi = t1["joint_limits"][key]
        assert j.lower < j.upper and _close(j.lower / FILE_UNITS[i], lo) and _close(j.upper / FILE_UNITS[i], hi)
        assert j.max_speed > 0 and j.max_accel > 0
    assert p.a1_m > 0 and p.a2_m > 0 and p.max_payload_kg >= 0 and p.gravity_m_s2 >= 0
    assert _close(p.a1_m / MM, t1["arm_length_mm"]["first"]) and _close(p.a2_m / MM, t1["arm_length_mm"]["second"])
    for i, link in enumerate(p.links):
        assert link.mass_kg > 0 and link.izz_com_kgm2 > 0 and _close(link.mass_kg, t2["mass_kg"][i])
    for i, m in enumerate(p.motors):
        for name in ("rated_power_W", "rated_speed_rad_s", "rated_torque_Nm", "kt_Nm_per_A", "kb_V_s_per_rad",
                     "resistance_ohm", "inductance_H", "gear_ratio", "inertia_kgm2", "rated_current_A",
                     "max_speed_rad_s"):
            assert getattr(m, name) > 0, (i, name)
        assert 0 < m.efficiency <= 1 and m.viscous_friction_Nms >= 0 and m.gear_loss_Nms >= 0
        assert m.counts_per_rev == m.encoder_lines * asm["encoder_quadrature"] and m.encoder_lines >= 1
        assert _close(m.kt_Nm_per_A / KGF_CM_TO_NM, t3["torque_constant_kgfcm_per_A"][i])
        assert _close(m.kb_V_s_per_rad / V_PER_KRPM_TO_V_S_PER_RAD, t3["voltage_constant_V_per_krpm"][i])
        assert _close(m.rated_speed_rad_s / RPM_TO_RAD_S, t3["rated_speed_rpm"][i])
        assert _close(m.resistance_ohm, t3["armature_resistance_ohm"][i])
        assert _close(m.inductance_H * 1e3, t3["armature_inductance_mH"][i])
        left, right = (float(x) for x in t3["gear_ratio"][i].split(":"))
        assert _close(m.gear_ratio, right / left)
    d = p.drive
    assert d.bus_voltage_V > 0 and d.speed_command_vmax_V > 0 and d.pwm_timer_resolution_ns > 0
    assert d.pwm_carrier_period_ns > 0 and timebase.TICK_NS % d.pwm_carrier_period_ns == 0
    assert 0 <= 4 * d.dead_time_ns < d.pwm_carrier_period_ns and 0 <= 4 * d.storage_time_ns < d.pwm_carrier_period_ns
    assert all(0 < lim < fs for lim, fs in zip(d.current_limit_A, d.current_adc_full_scale_A, strict=True))
    assert all(v >= 0 for _, v in _numbers(p.gains))
    pr = p.protection
    assert pr is not None
    assert all(lim < oc < fs for lim, oc, fs in zip(d.current_limit_A, pr.overcurrent_A, d.current_adc_full_scale_A,
                                                     strict=True))
    assert pr.following_error_samples >= 1 and all(c >= 1 for c in pr.following_error_limit_counts)
    assert pr.servo_watchdog_ticks >= 1 and pr.plant_watchdog_ticks >= 1
    assert all(t > 0 for t in pr.thermal_time_constant_s) and all(m >= 0 for m in pr.soft_limit_margin)


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def _check_accepted_job(path: Path, job: Job, params: RobotParams) -> None:
    """What an accepted job guarantees; plus its round trip through the file format (SI -> file -> SI)."""
    raw = _as_loaded(path)
    assert job.start in job.points and set(job.points) == {str(k) for k in raw["points"]}
    for name, pt in job.points.items():
        q = np.array(pt.q)
        check_joint_limits(params, q)                                   # finite and inside the limits
        assert np.allclose(pt.pose, forward_kinematics(params, q), rtol=0, atol=1e-12)
        spec = raw["points"][name]
        if pt.taught == "joints":
            assert np.allclose(q / FILE_UNITS, spec["joints"], rtol=1e-12, atol=1e-9)
        else:   # the IK solution reaches the taught pose
            x, y, z, phi = spec["xyz"]
            assert np.allclose(np.array(pt.pose[:3]) / MM, [x, y, z], rtol=0, atol=1e-6), (name, pt.pose, spec)
            assert abs(_wrap(pt.pose[3] - phi * DEG)) < 1e-9
    for m in job.motions:
        assert m.type in ("ptp", "lin", "circ") and m.to in job.points and (m.via in job.points) == (m.type == "circ")
        assert 0 < m.speed_pct <= 100 and 0 < m.accel_pct <= 100
        assert 0 <= m.payload_kg <= params.max_payload_kg and 0 <= m.dwell_s <= MAX_TIME_S
    assert 0 <= job.settle_s <= MAX_TIME_S
    again = path.with_name(path.stem + "_roundtrip.yaml")
    again.write_text(_dump({
        "job": job.name, "robot": raw.get("robot"), "start": job.start, "settle": job.settle_s,
        "points": {n: {"joints": [float(v) for v in np.array(pt.q) / FILE_UNITS]} for n, pt in job.points.items()},
        "motions": [{"type": m.type, "to": m.to, **({"via": m.via} if m.via else {}), "speed": m.speed_pct,
                     "accel": m.accel_pct, "payload": m.payload_kg, "dwell": m.dwell_s} for m in job.motions],
    }))
    back = load_job(again, params)
    assert [dataclasses.replace(m, line=None) for m in back.motions] == [
        dataclasses.replace(m, line=None) for m in job.motions]
    for name, pt in job.points.items():
        assert np.allclose(back.points[name].q, pt.q, rtol=1e-12, atol=1e-15)


def _check_plan(plan: Plan, params: RobotParams) -> None:
    """The sampled plan stays inside the joint limits and below the maximum joint speeds."""
    assert math.isfinite(plan.duration_s) and plan.duration_ticks >= 0
    t = np.linspace(0.0, plan.duration_s + plan.settle_s, 400)
    q, qd, qdd = plan.sample(t)
    assert np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(qdd).all()
    lo = np.array([j.lower for j in params.joints])
    hi = np.array([j.upper for j in params.joints])
    vmax = np.array([j.max_speed for j in params.joints])
    assert (q >= lo - 1e-9).all() and (q <= hi + 1e-9).all()
    assert (np.abs(qd) <= vmax * (1 + 1e-9)).all(), np.abs(qd).max(axis=0) / vmax
    assert np.allclose(q[-1], plan.q_end, atol=1e-12)


def _check_job_outcome(path: Path) -> None:
    try:
        job = load_job(path, PARAMS)
    except JobError as exc:
        assert str(path) in str(exc) and exc.field and exc.reason
        return
    assert isinstance(job, Job)
    _check_accepted_job(path, job, PARAMS)
    try:
        plan = Plan(PARAMS, job)
    except PlanError as exc:
        assert str(path) in str(exc) and exc.field and exc.reason
        return
    _check_plan(plan, PARAMS)


def _write(tmp_path: Path, text: str, name: str = "job.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- job files


def test_valid_base_job_plans(tmp_path):
    path = _write(tmp_path, _dump(VALID_JOB))
    job = load_job(path, PARAMS)
    _check_accepted_job(path, job, PARAMS)
    plan = Plan(PARAMS, job)
    assert plan.duration_ticks > 0
    _check_plan(plan, PARAMS)


def test_default_robot_file_is_valid():
    _check_accepted_robot(PARAMS, DEFAULT_ROBOT)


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


def _check_robot_outcome(path: Path) -> RobotParams | None:
    try:
        p = load_robot(path)
    except ParameterError as exc:
        assert str(path) in str(exc) and exc.key and exc.reason
        return None
    assert isinstance(p, RobotParams) and p.protection is not None
    _check_accepted_robot(p, _as_loaded(path))
    return p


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


SECTIONS = sorted(k for k, v in DEFAULT_ROBOT.items() if isinstance(v, dict))


@pytest.mark.parametrize("factor", [0.0, -1.0, 1e-300, 1e300, math.nan, 3.0, 0.5])
@pytest.mark.parametrize("section", SECTIONS)
def test_scaled_robot_section(tmp_path, section, factor):
    """Every number of one section scaled: zero, negative, denormal, huge, NaN.

    Negative and NaN are refused in every section (each holds a number that must be positive or
    finite); zero everywhere but in ``gains_si`` (all gains may be 0: no control action). What
    loads must pass the accepted-robot checks (finite SI values, ranges, conversion).
    """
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
    p = _check_robot_outcome(_write(tmp_path, _dump(d), "robot.yaml"))
    if factor < 0 or math.isnan(factor) or (factor == 0 and section != "gains_si"):
        assert p is None, f"{section} x {factor} must be refused"
    if factor == 0 and section == "gains_si":
        assert p is not None and all(v == 0 for _, v in _numbers(p.gains))


def _number_leaves(d, prefix=()):
    """Path of every number (not bool) in the robot file, lists included."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        if isinstance(v, (dict, list)):
            out += _number_leaves(v, prefix + (k,))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(prefix + (k,))
    return out


LEAVES = _number_leaves(DEFAULT_ROBOT)


@pytest.mark.parametrize("value", [0, -1.0, math.nan, 1e300])
def test_every_number_of_the_robot_file_alone(tmp_path, value):
    """One number at a time set to zero, negative, NaN or huge: refused naming a key of its section,
    or accepted and then valid (the accepted-robot checks above)."""
    assert len(LEAVES) > 100
    dump = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    f = tmp_path / "robot.yaml"
    refused = 0
    for path in LEAVES:
        d = copy.deepcopy(DEFAULT_ROBOT)
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        parent[path[-1]] = value
        f.write_text(yaml.dump(d, Dumper=dump, sort_keys=False))
        try:
            p = load_robot(f)
        except ParameterError as exc:
            refused += 1
            assert exc.key.split(".")[0] == path[0] or exc.key == "table4_control", (path, exc.key)
            continue
        _check_accepted_robot(p, d)
    if math.isnan(value):
        assert refused == len(LEAVES)      # nothing non-finite is ever accepted


def test_a_robot_file_number_in_exponent_form_is_checked_as_the_loader_reads_it(tmp_path):
    """Found by the fuzzer: ``0E0`` is a number to the loaders (scara_common.inputfile), a string to
    PyYAML alone; the accepted file's checks read it as the loaders do."""
    d = copy.deepcopy(DEFAULT_ROBOT)
    d["table1_specification"]["joint_limits"]["A_deg"][0] = "0E0"
    text = _dump(d)
    assert "0E0" in text and yaml.safe_load(text)["table1_specification"]["joint_limits"]["A_deg"][0] == "0E0"
    p = _check_robot_outcome(_write(tmp_path, text, "robot.yaml"))
    assert p is not None and p.joints[0].lower == 0.0
