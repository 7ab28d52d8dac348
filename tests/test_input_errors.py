"""The error contract of every command (docs/faults.md, "The error contract"), one class of bad input
at a time: exit 2 with ONE line ``error: <file>[:<line>]: <field or option>: <reason>`` on stderr,
nothing started, nothing written, the user's files unchanged.

The commands are called in-process through their ``main(argv)`` (the same functions the scripts
exec), so a traceback would fail the test instead of printing.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import struct
from pathlib import Path

import pytest
import yaml
from scara_bringup import cli as simulate
from scara_common import inputfile
from scara_common.inputfile import InputError
from scara_common.params import DEFAULT_PATH, ParameterError, load_robot
from scara_design import report, sizing, sweep
from scara_engine.compiled import run_compiled
from scara_main import teach
from scara_main.job import JobError, load_job
from scara_main.planner import Plan
from testkit import TINY_JOB

ROOT = Path(__file__).resolve().parents[1]
# error: FILE[:LINE]: FIELD: REASON  (FILE may be absent for a pure option error)
ERROR_LINE = re.compile(r"^error: (?:(?P<file>(?!--).+?)(?::(?P<line>\d+))?: )?"
                        r'(?P<field>(?:[^:\s"]|"(?:[^"\\]|\\.)*")(?:[^:"]|"(?:[^"\\]|\\.)*")*): (?P<reason>\S.*)$')
COMMANDS = {"simulate": simulate.main, "size": sizing.main, "sweep": sweep.main, "teach": teach.main,
            "report": report.main}


def _tree(d: Path) -> dict[str, bytes | None]:
    """Every path below ``d`` with its bytes (None for a directory)."""
    return {str(p.relative_to(d)): (None if p.is_dir() else p.read_bytes()) for p in sorted(d.rglob("*"))}


def refused(capsys, command: str, *argv, where: Path | None = None) -> re.Match:
    """Run ``command`` with ``argv``: exit 2, one error line of the contract, nothing changed in ``where``."""
    before = _tree(where) if where is not None else None
    capsys.readouterr()
    rc = COMMANDS[command]([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, (command, argv, rc, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    m = ERROR_LINE.match(lines[0])
    assert m, lines[0]
    assert "Traceback" not in err
    if where is not None:
        assert _tree(where) == before, "a refused command changed or left files"
    return m


@pytest.fixture()
def job(tmp_path: Path) -> Path:
    p = tmp_path / "job.yaml"
    p.write_text(TINY_JOB)
    return p


# --------------------------------------------------------------------------- numbers that overflow


def test_integer_too_large_in_a_job_every_command(capsys, tmp_path, job):
    job.write_text(TINY_JOB.replace("speed: 100", "speed: " + "9" * 400))
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50]}\n")
    for cmd, argv in (("simulate", [job, "--engine", "inprocess", "--out", tmp_path / "o1"]),
                      ("size", [job, "--out", tmp_path / "o2"]), ("sweep", [spec, "--out", tmp_path / "o3"]),
                      ("teach", [job, "p2", "--joints", 1, 30, 10, 0])):
        m = refused(capsys, cmd, *argv, where=tmp_path)
        assert m["file"] == str(job) and m["line"] == "7" and m["field"] == "motions[0].speed", (cmd, m[0])
        assert "integer too large" in m["reason"]


def test_integer_too_large_in_a_robot_file(capsys, tmp_path, job):
    robot = tmp_path / "robot.yaml"
    robot.write_text(DEFAULT_PATH.read_text().replace("gravity_m_s2: 9.81", "gravity_m_s2: 1" + "0" * 330))
    assert robot.read_text() != DEFAULT_PATH.read_text()
    with pytest.raises(ParameterError) as e:
        load_robot(robot)
    assert e.value.line is not None and "integer too large" in e.value.reason
    for cmd, argv in (("simulate", [job, "--engine", "inprocess", "--robot", robot, "--out", tmp_path / "o"]),
                      ("size", [job, "--robot", robot, "--out", tmp_path / "o"])):
        m = refused(capsys, cmd, *argv, where=tmp_path)
        assert m["file"] == str(robot) and m["field"].startswith("assumed"), m[0]


# --------------------------------------------------------------------------- aliases, duplicates


@pytest.mark.parametrize("text", [
    "job: a\npoints: &p {p0: *p}\nstart: p0\nmotions: []\n",          # a mapping containing itself
    "job: a\npoints: {}\nstart: p0\nmotions: &m [*m]\n",               # a list containing itself
    "job: a\npoints: &p {<<: *p}\nstart: p0\nmotions: []\n",           # a merge of itself
])
def test_self_referencing_alias_in_a_job(capsys, tmp_path, text):
    p = tmp_path / "job.yaml"
    p.write_text(text)
    with pytest.raises(JobError) as e:
        load_job(p)
    assert e.value.line in (2, 4) and "contains itself" in e.value.reason
    refused(capsys, "size", p, "--out", tmp_path / "o", where=tmp_path)


def test_alias_bomb_is_refused(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as e:
        inputfile.load(p)
    assert "more than" in e.value.reason


def test_duplicate_key_in_a_robot_file(capsys, tmp_path, job):
    text = DEFAULT_PATH.read_text()
    assert "max_payload_kg:" in text
    robot = tmp_path / "robot.yaml"
    robot.write_text(re.sub(r"(\n(\s*)max_payload_kg: .*\n)", r"\1\2max_payload_kg: 40\n", text, count=1))
    with pytest.raises(ParameterError) as e:
        load_robot(robot)
    assert e.value.field.endswith("max_payload_kg") and e.value.reason == "duplicate key" and e.value.line
    refused(capsys, "simulate", job, "--engine", "inprocess", "--robot", robot, "--out", tmp_path / "o",
            where=tmp_path)


def test_duplicate_key_in_a_sweep_spec(capsys, tmp_path, job):
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid:\n  speed_pct: [50]\n  speed_pct: [60]\n")
    m = refused(capsys, "sweep", spec, "--out", tmp_path / "o", where=tmp_path)
    assert (m["file"], m["line"], m["field"], m["reason"]) == (str(spec), "4", "grid.speed_pct", "duplicate key")


def test_yaml_error_in_a_sweep_spec_names_the_file(capsys, tmp_path, job):
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50\n")
    m = refused(capsys, "sweep", spec, "--out", tmp_path / "o", where=tmp_path)
    assert m["file"] == str(spec) and m["line"] and "<unicode string>" not in m[0]


# --------------------------------------------------------------------------- numbers, encodings, NUL


def test_exponent_numbers_are_numbers(tmp_path):
    p = tmp_path / "job.yaml"
    p.write_text(TINY_JOB.replace("speed: 100", "speed: 1e2").replace("payload: 0.0", "payload: 1e-9")
                 .replace("settle: 0.06", "settle: 6E-2"))
    j = load_job(p)
    assert j.motions[0].speed_pct == 100.0 and j.motions[0].payload_kg == 1e-9 and j.settle_s == 0.06
    assert inputfile.parse("x", "a: 1e6\nb: -2.5e+3\nc: '1e6'\nd: 1e\ne: 1_0e1\n").data == {
        "a": 1e6, "b": -2500.0, "c": "1e6", "d": "1e", "e": 100.0}
    # what dump writes reads back: a string that looks like a number stays a string
    data = {"job": "1e6", "x": 1e-9}
    assert inputfile.parse("x", inputfile.dump(data)).data == data


def test_non_utf8_names_the_right_file(capsys, tmp_path, job):
    bad = b"job: tiny\n# caf\xe9\n"
    robot = tmp_path / "robot.yaml"
    robot.write_bytes(DEFAULT_PATH.read_bytes() + b"\n# \xff\xfe\n")
    n_lines = DEFAULT_PATH.read_bytes().count(b"\n") + 2
    m = refused(capsys, "simulate", job, "--engine", "inprocess", "--robot", robot, "--out", tmp_path / "o",
                where=tmp_path)
    assert m["file"] == str(robot) and m["line"] == str(n_lines) and "not UTF-8" in m["reason"]
    # the job's own robot: the job's line names the robot file and its problem
    job.write_text(TINY_JOB + "robot: robot.yaml\n")
    m = refused(capsys, "size", job, "--out", tmp_path / "o", where=tmp_path)
    assert m["file"] == str(job) and m["field"] == "robot" and str(robot) in m["reason"] and "UTF-8" in m["reason"]
    job.write_bytes(bad)
    m = refused(capsys, "simulate", job, "--engine", "inprocess", "--out", tmp_path / "o", where=tmp_path)
    assert (m["file"], m["line"]) == (str(job), "2") and "0xe9" in m["reason"]
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(b"job: job.yaml\n\xc3(\n")
    m = refused(capsys, "sweep", spec, where=tmp_path)
    assert (m["file"], m["line"]) == (str(spec), "2")


def test_nul_and_control_characters_in_a_job_name(capsys, tmp_path, job):
    for name in ('"a\\0b"', '"tab\\there"', '"bell\\a"'):
        job.write_text(TINY_JOB.replace("job: tiny", f"job: {name}"))
        with pytest.raises(JobError) as e:
            load_job(job)
        assert e.value.line == 1 and e.value.field == "job"
        refused(capsys, "simulate", job, "--engine", "inprocess", "--out", tmp_path / "o", where=tmp_path)


# --------------------------------------------------------------------------- output locations


def _impossible_outs(tmp_path: Path) -> dict[str, Path]:
    f = tmp_path / "a_file"
    f.write_text("x")
    return {"a file": f, "below a file": f / "run", "proc": Path("/proc/scara_run"), "sys": Path("/sys/scara/x")}


@pytest.mark.parametrize("command", ["simulate", "size", "sweep"])
def test_outputs_that_cannot_be_created(capsys, tmp_path, job, command):
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50]}\n")
    first = {"simulate": [job, "--engine", "inprocess"], "size": [job], "sweep": [spec]}[command]
    for what, out in _impossible_outs(tmp_path).items():
        m = refused(capsys, command, *first, "--out", out, where=tmp_path)
        assert m["field"] == "--out" and m["file"] == str(out), (what, m[0])
    m = refused(capsys, command, *first, "--out", "", where=tmp_path)
    assert m["field"] == "--out" and "empty" in m["reason"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only directory")
def test_output_in_a_read_only_directory(capsys, tmp_path, job):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        m = refused(capsys, "size", job, "--out", ro / "x", where=tmp_path)
        assert "not writable" in m["reason"]
    finally:
        ro.chmod(0o755)


def test_check_output_dir_refuses_a_read_only_parent(tmp_path, monkeypatch):
    """The permission rule itself (root bypasses file modes, so os.access is faked here)."""
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == tmp_path else real(p, mode))
    with pytest.raises(InputError) as e:
        inputfile.check_output_dir(tmp_path / "new" / "run")
    assert "not writable" in e.value.reason and not (tmp_path / "new").exists()


def test_make_output_dir_removes_what_it_created(tmp_path):
    created = inputfile.make_output_dir(tmp_path / "a" / "b" / "c")
    assert created == [tmp_path / "a", tmp_path / "a" / "b", tmp_path / "a" / "b" / "c"]
    assert (tmp_path / "a" / "b" / "c").is_dir() and not any((tmp_path / "a" / "b" / "c").iterdir())
    inputfile.remove_created(created)
    assert not (tmp_path / "a").exists()


# --------------------------------------------------------------------------- damaged run directories


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("run")
    (d / "job.yaml").write_text(TINY_JOB)
    run_compiled(d / "job.yaml", out_dir=d / "run", mode="averaged", progress=False)
    assert (d / "run" / "bag" / "metadata.yaml").is_file()
    return d / "run"


def _damaged(good: Path, tmp_path: Path, damage) -> Path:
    d = tmp_path / "run"
    shutil.copytree(good, d)
    shutil.rmtree(d / "report", ignore_errors=True)
    damage(d)
    return d


def _mcap(d: Path) -> Path:
    (f,) = (d / "bag").glob("*.mcap")
    return f


DAMAGE = {
    "truncated to its header": (lambda d: _mcap(d).write_bytes(_mcap(d).read_bytes()[:100]), "bag"),
    "empty MCAP": (lambda d: _mcap(d).write_bytes(b""), "bag"),
    "missing MCAP": (lambda d: _mcap(d).unlink(), "bag"),
    "garbage MCAP": (lambda d: _mcap(d).write_bytes(os.urandom(4000)), "bag"),
    "summary not JSON": (lambda d: (d / "summary.json").write_text("{nope"), "<file>"),
    "summary not an object": (lambda d: (d / "summary.json").write_text("[1, 2]"), "<top>"),
    "summary not UTF-8": (lambda d: (d / "summary.json").write_bytes(b'{"a": "\xff"}'), "<file>"),
    "invalid robot.yaml": (lambda d: (d / "robot.yaml").write_text("assumed: [1, 2\n"), "<yaml>"),
    "report is a file": (lambda d: (d / "report").write_text("x"), "report"),
    "no bag": (lambda d: shutil.rmtree(d / "bag"), "<run>"),
}


@pytest.mark.parametrize("name", sorted(DAMAGE))
def test_damaged_run_directory(capsys, tmp_path, good_run, name):
    damage, field = DAMAGE[name]
    d = _damaged(good_run, tmp_path, damage)
    m = refused(capsys, "report", d, where=tmp_path)
    assert m["field"] == field, m[0]
    assert m["file"].startswith(str(d)), m[0]


def _chunk_starts(data: bytes) -> list[int]:
    """Offsets of the MCAP chunk records (opcode 0x06) at the top level of the file."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            out.append(pos)
        if op == 0x0F:   # data end
            break
        pos += 9 + length
    return out


def test_damaged_bag_recovered_for_the_report(capsys, tmp_path, good_run):
    """A bag cut inside its last chunk (the writer died): the report is made from the messages of the
    complete chunks (a warning says so); the bag itself is left as it was."""
    data = _mcap(good_run).read_bytes()
    chunks = _chunk_starts(data)
    if len(chunks) < 2:
        pytest.skip("the run's bag is one chunk: nothing complete to recover from a cut inside it")
    d = _damaged(good_run, tmp_path, lambda d: _mcap(d).write_bytes(data[:chunks[-1] + 100]))
    bag_before = _tree(d / "bag")
    capsys.readouterr()
    assert report.main([str(d)]) == 0
    err = capsys.readouterr().err
    assert "recovered from its complete chunks" in err and (d / "report" / "index.html").is_file(), err
    assert _tree(d / "bag") == bag_before


def test_report_with_an_unparsable_metadata_yaml(capsys, tmp_path, good_run):
    """The messages are read from the MCAP file itself (its chunks, or the recovery): the report is
    written; a warning names the damage when the recovery was needed."""
    d = _damaged(good_run, tmp_path, lambda d: (d / "bag" / "metadata.yaml").write_text("a: [\n"))
    capsys.readouterr()
    assert report.main([str(d)]) == 0
    assert (d / "report" / "index.html").is_file()
    assert "Traceback" not in capsys.readouterr().err


# --------------------------------------------------------------------------- sweep specs


SPEC_ERRORS = {
    "random uniform not a pair": ("random: {seed: 1, count: 2, params: {speed_pct: {uniform: 5}}}",
                                  "random.params.speed_pct.uniform"),
    "random log_uniform lo 0": ("random: {seed: 1, count: 2, params: {payload_kg: {log_uniform: [0, 1]}}}",
                                "random.params.payload_kg.log_uniform"),
    "random lo above hi": ("random: {seed: 1, count: 2, params: {speed_pct: {uniform: [80, 20]}}}",
                           "random.params.speed_pct.uniform"),
    "random unknown distribution": ("random: {seed: 1, count: 2, params: {speed_pct: {normal: [1, 2]}}}",
                                    "random.params.speed_pct.normal"),
    "random int_uniform floats": ("random: {seed: 1, count: 2, params: {speed_pct: {int_uniform: [1.5, 9]}}}",
                                  "random.params.speed_pct.int_uniform"),
    "random empty choice": ("random: {seed: 1, count: 2, params: {motor.A: []}}", "random.params.motor.A"),
    "count 0": ("random: {seed: 1, count: 0, params: {speed_pct: [50]}}", "random.count"),
    "count negative": ("random: {seed: 1, count: -3, params: {speed_pct: [50]}}", "random.count"),
    "count quoted": ("random: {seed: 1, count: '3', params: {speed_pct: [50]}}", "random.count"),
    "seed not an integer": ("random: {seed: x, count: 2, params: {speed_pct: [50]}}", "random.seed"),
    "negative band": ("settle_band_mm: -0.05\ngrid: {speed_pct: [50]}", "settle_band_mm"),
    "band zero": ("settle_band_mm: 0\ngrid: {speed_pct: [50]}", "settle_band_mm"),
    "quoted boolean": ("keep_bags: 'false'\ngrid: {speed_pct: [50]}", "keep_bags"),
    "unknown key": ("grids: {speed_pct: [50]}", "grids"),
    "empty grid list": ("grid: {speed_pct: []}", "grid.speed_pct"),
    "grid typo key": ("grid:\n  gains_si.speed_kp_typo[0]: [1.0]", "grid.gains_si.speed_kp_typo[0]"),
    "motor not a name": ("grid: {motor.A: [3]}", "grid.motor.A"),
    "mode": ("mode: fast\ngrid: {speed_pct: [50]}", "mode"),
}


@pytest.mark.parametrize("name", sorted(SPEC_ERRORS))
def test_sweep_spec_error(capsys, tmp_path, job, name):
    body, field = SPEC_ERRORS[name]
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\n" + body + "\n")
    m = refused(capsys, "sweep", spec, "--out", tmp_path / "out", where=tmp_path)
    assert m["file"] == str(spec) and m["field"] == field and m["line"], m[0]


@pytest.mark.parametrize("value", [5, "[job.yaml]", "''", "no_such.yaml", "."])
def test_sweep_job_not_a_file_name(capsys, tmp_path, job, value):
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"job: {value}\ngrid: {{speed_pct: [50]}}\n")
    m = refused(capsys, "sweep", spec, "--out", tmp_path / "out", where=tmp_path)
    assert (m["file"], m["line"], m["field"]) == (str(spec), "1", "job"), m[0]


@pytest.mark.parametrize("grid,robot", [
    ("{speed_pct: [50, 0]}", None), ("{speed_pct: [1000]}", None), ("{payload_kg: [99]}", None),
    ("{table2_links.mass_kg[0]: [-3.0]}", None), ("{gains_si.position_kp_per_s: [[1, 2]]}", None),
    ("{speed_pct: [50]}", "negative_mass"),
])
def test_sweep_values_checked_before_the_first_run(capsys, tmp_path, job, grid, robot, monkeypatch):
    ran = []
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: ran.append(a))
    spec = tmp_path / "spec.yaml"
    text = f"job: job.yaml\ngrid: {grid}\n"
    if robot:
        raw = yaml.safe_load(DEFAULT_PATH.read_text())
        raw["table2_links"]["mass_kg"][1] = -2.0
        (tmp_path / "r.yaml").write_text(yaml.safe_dump(raw))
        text += "robot: r.yaml\n"
    spec.write_text(text)
    m = refused(capsys, "sweep", spec, "--out", tmp_path / "out", where=tmp_path)
    assert m["file"] == str(spec) and not ran, m[0]


def test_sweep_job_that_does_not_plan(capsys, tmp_path, job):
    job.write_text(TINY_JOB.replace("p1: {joints: [2.0, 30.0, 10.0, 0.0]}", "p1: {joints: [2.0, 30.0, 10.0, 0.0]}\n"
                                    "  p2: {xyz: [300.0, 0.0, -100.0, 0.0]}")
                   .replace("- {type: ptp, to: p1", "- {type: lin, to: p2, speed: 100}\n  - {type: ptp, to: p1"))
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [100]}\n")
    try:
        Plan(load_robot(), load_job(job))
    except JobError:
        m = refused(capsys, "sweep", spec, "--out", tmp_path / "out", where=tmp_path)
        assert m["field"].startswith("run {speed_pct=100}"), m[0]
    else:  # pragma: no cover - the job above is meant not to plan
        pytest.fail("the job should not plan (lin through the singular stretched arm)")


def test_sweep_results_columns_differ(capsys, tmp_path, job):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("run_id,other,status\n")
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50]}\n")
    m = refused(capsys, "sweep", spec, "--out", out, where=tmp_path)
    assert (m["file"], m["line"], m["field"]) == (str(out / "results.csv"), "1", "columns")


def test_sweep_unreachable_scheduler(capsys, tmp_path, job):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                        # a port nobody listens on: connection refused at once
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50]}\n")
    for addr in (f"tcp://127.0.0.1:{port}", "no-such-scheme://x", "tcp://127.0.0.1:99999"):
        m = refused(capsys, "sweep", spec, "--out", tmp_path / "out", "--scheduler", addr, where=tmp_path)
        assert m["file"] is None and m["field"] == "--scheduler" and addr in m["reason"], m[0]
    assert not (tmp_path / "out").exists()


def test_sweep_workers_option(capsys, tmp_path, job):
    spec = tmp_path / "spec.yaml"
    spec.write_text("job: job.yaml\ngrid: {speed_pct: [50]}\n")
    m = refused(capsys, "sweep", spec, "--workers", 0, where=tmp_path)
    assert m["file"] is None and m["field"] == "--workers"


# --------------------------------------------------------------------------- teach


def test_teach_long_point_name_refused_before_writing(capsys, tmp_path, job):
    before = job.read_bytes()
    m = refused(capsys, "teach", job, "p" * 2000, "--joints", 1, 30, 10, 0, where=tmp_path)
    assert m["field"] == "points." + "p" * 2000 and "at most" in m["reason"]
    assert job.read_bytes() == before


def test_teach_never_writes_what_does_not_load(capsys, tmp_path, job):
    job.write_text(TINY_JOB.replace("to: p1", "to: p9"))
    m = refused(capsys, "teach", job, "p5", "--joints", 1, 30, 10, 0, where=tmp_path)
    assert m["file"] == str(job) and "file unchanged" in m["reason"] and "p9" in m["reason"]
    assert ".job.yaml." not in m[0]                     # never the temporary file's name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job.yaml"]


def test_teach_a_job_that_does_not_parse(capsys, tmp_path, job):
    job.write_bytes(TINY_JOB.encode() + b"# \xff\n")
    m = refused(capsys, "teach", job, "p5", "--joints", 1, 30, 10, 0, where=tmp_path)
    assert m["file"] == str(job) and "UTF-8" in m["reason"]
    job.write_text(TINY_JOB + "start: p1\n")
    m = refused(capsys, "teach", job, "p5", "--joints", 1, 30, 10, 0, where=tmp_path)
    assert m["reason"] == "duplicate key" and m["line"] == "9"


def test_teach_then_load(capsys, tmp_path, job):
    assert teach.main([str(job), "p5", "--joints", "1", "30", "10", "0"]) == 0
    assert "p5" in load_job(job).points


# --------------------------------------------------------------------------- help


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_help_states_the_exit_status(capsys, command):
    with pytest.raises(SystemExit) as e:
        COMMANDS[command](["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "exit" in text.lower() and "2" in text, text



def test_robot_file_the_plant_cannot_integrate(tmp_path):
    """Found by the fuzzer: a rated torque of 33603 kgf cm on W made the gear loss so large that the
    plant's state became non-finite at tick 43; the robot file is refused, naming the section."""
    raw = yaml.safe_load(DEFAULT_PATH.read_text())
    raw["table3_motors"]["rated_torque_kgfcm"][3] = 33603
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    with pytest.raises(ParameterError) as e:
        load_robot(p)
    assert e.value.field == "table3_motors" and "axis W" in e.value.reason and "gear loss" in e.value.reason
    raw["table3_motors"]["rated_torque_kgfcm"][3] = 330    # 10x the paper's: still integrable
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    load_robot(p)
