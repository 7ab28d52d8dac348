"""Property-based fuzzing of every command's inputs (docs/faults.md, "The error contract").

Mutations of a valid job, robot file and sweep spec (structured: a value replaced by another type,
a huge or non-finite number, a key deleted, duplicated or added, an alias; and byte-level: bytes
inserted, deleted or replaced, the file cut short, non-UTF-8), damaged run directories and
impossible output locations go to ``simulate`` (``--engine inprocess --fast``, never ROS), ``size``,
``sweep`` (its validation path: the runs themselves are stubbed), ``teach`` and ``report``, called
in-process through their ``main(argv)``. Each outcome is either

- exit 2 with ONE stderr line ``error: <file>[:<line>]: <field or option>: <reason>``, and the
  directory tree holding the inputs exactly as before (nothing written, nothing left behind), or
- a valid run (exit 0 and the command's outputs);

an exception (a traceback) fails the test. The plots of ``size`` and ``report`` are stubbed (their
inputs are what is fuzzed, not matplotlib).

Size: the CI profile (hypothesis' default) runs a few dozen examples per command (the file well
under a minute); ``pytest tests/test_fuzz_cli.py --hypothesis-profile=long`` runs the long local
profile registered in tests/conftest.py.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scara_bringup import cli as simulate
from scara_common.params import DEFAULT_PATH
from scara_design import figures, report, sizing, sweep
from scara_engine.compiled import run_compiled
from scara_main import teach
from scara_main.job import load_job

TINY_JOB = """\
job: tiny
robot: null
points:
  p0: {joints: [0.0, 30.0, 10.0, 0.0]}
  p1: {joints: [2.0, 30.0, 10.0, 0.0]}
  q1: {xyz: [400.0, 100.0, -120.0, 30.0], elbow: left}
start: p0
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 0.0, dwell: 0.01}
settle: 0.05
"""
SPEC = """\
job: job.yaml
robot: null
mode: averaged
settle_band_mm: 0.05
keep_bags: false
grid:
  speed_pct: [50, 100]
  motor.A: [paper_A_200W]
  gains_si.speed_kp_A_s_per_rad[0]: [0.6]
"""
RANDOM_SPEC = """\
job: job.yaml
random:
  seed: 1
  count: 3
  params:
    payload_kg: {uniform: [0, 2]}
    gains_si.position_kp_per_s[0]: {log_uniform: [10, 60]}
    speed_pct: {int_uniform: [20, 90]}
    motor.W: [paper_W_60W, alt_30W]
"""
ERROR_LINE = re.compile(r"^error: (?:(?P<file>(?!--).+?)(?::(?P<line>\d+))?: )?"
                        r'(?P<field>(?:[^:\s"]|"(?:[^"\\]|\\.)*")(?:[^:"]|"(?:[^"\\]|\\.)*")*): (?P<reason>\S.*)$')
ROBOT_TEXT = DEFAULT_PATH.read_text()


def examples(ci: int) -> int:
    """``ci`` examples under the default (CI) profile, the loaded profile's count otherwise."""
    return ci if settings.get_current_profile_name() == "default" else settings().max_examples


def fuzz(ci: int):
    return settings(max_examples=examples(ci), deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


# --------------------------------------------------------------------------- mutations

BAD_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.just(10**400), st.just(-(10**320)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["1e6", "1e-9", "-1e400", "0x1F", "0o17", "1_000", "12:30", "~", ".nan", "-.inf", "yes", "off",
                     "p0", "p1", "home", "1:0", "1:100", "ptp", "lin", "circ", "left", "", "a\x00b", "\x07",
                     "x" * 1500, "false", "*alias", "&anchor x"]),
    st.text(max_size=12),
)
BAD_VALUES = st.one_of(BAD_SCALARS, st.lists(BAD_SCALARS, max_size=5),
                       st.dictionaries(st.text(max_size=5), BAD_SCALARS, max_size=3))


def _paths(d, prefix=()):
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


@st.composite
def structured(draw, text: str) -> str:
    """``text`` (YAML) with 1-3 mutations of its data: delete, replace, add a key; dumped again."""
    d = yaml.safe_load(text)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(d)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        op = draw(st.sampled_from(["delete", "replace", "replace", "replace", "add"]))
        if op == "delete":
            del parent[path[-1]]
        elif op == "replace":
            parent[path[-1]] = draw(BAD_VALUES)
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(BAD_VALUES)
    return yaml.safe_dump(d, sort_keys=False, allow_unicode=True, width=1 << 20)


@st.composite
def textual(draw, text: str) -> str:
    """``text`` with one line-level edit: a line duplicated (duplicate keys), an alias/anchor pair
    or a self-referencing alias put on a value, a number replaced by an exponent or huge integer."""
    lines = text.splitlines()
    i = draw(st.integers(0, len(lines) - 1))
    op = draw(st.sampled_from(["dup", "self_alias", "alias", "exp", "huge", "bomb", "tab", "nul_escape"]))
    ln = lines[i]
    if op == "dup":
        lines.insert(i, ln)
    elif op == "self_alias" and ":" in ln and not ln.rstrip().endswith(":"):
        key, _, _ = ln.partition(":")
        lines[i] = f"{key}: &self [*self]"
    elif op == "alias" and ":" in ln:
        key, _, value = ln.partition(":")
        lines[i] = f"{key}: &a {value.strip() or 'null'}"
        lines.append(f"extra_{i}: *a")
    elif op in ("exp", "huge"):
        new = draw(st.sampled_from(["1e2", "5e-2", "2E+1", "1e400", "-1e-400"])) if op == "exp" else "9" * 350
        lines[i] = re.sub(r"(?<![\w.])\d+(\.\d+)?(?![\w.])", new, ln, count=1)
    elif op == "bomb":
        lines = ["b0: &b0 [x, x, x, x, x, x, x, x]",
                 *[f"b{k}: &b{k} [{', '.join([f'*b{k - 1}'] * 8)}]" for k in range(1, 8)], *lines]
    elif op == "tab":
        lines[i] = "\t" + ln
    else:
        lines[i] = ln.replace(": ", ': "\\0', 1) + ('"' if ": " in ln else "")
    return "\n".join(lines) + "\n"


@st.composite
def bytewise(draw, text: str) -> bytes:
    """``text`` encoded, then 1-4 byte edits: insert, delete, replace (any byte: non-UTF-8 too), cut."""
    b = bytearray(text.encode())
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "cut"]))
        pos = draw(st.integers(0, max(len(b) - 1, 0)))
        if op == "insert":
            b[pos:pos] = draw(st.binary(min_size=1, max_size=6))
        elif op == "delete":
            del b[pos:pos + draw(st.integers(1, 20))]
        elif op == "replace" and b:
            b[pos] = draw(st.integers(0, 255))
        elif op == "cut":
            del b[pos:]
    return bytes(b)


def mutations(text: str) -> st.SearchStrategy[bytes]:
    return st.one_of(structured(text).map(str.encode), textual(text).map(str.encode), bytewise(text))


# --------------------------------------------------------------------------- the check


def _tree(d: Path) -> dict[str, bytes | None]:
    out = {}
    for p in sorted(d.rglob("*")):
        out[str(p.relative_to(d))] = None if p.is_dir() or not p.is_file() else p.read_bytes()
    return out


@contextlib.contextmanager
def workspace() -> Iterator[Path]:
    d = Path(tempfile.mkdtemp(prefix="fuzz-cli-"))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def outcome(capsys, main, argv, where: Path) -> int:
    """Run ``main(argv)``; exit 2 must be one contract line with ``where`` unchanged, else exit 0."""
    before = _tree(where)
    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:   # a usage error (inputfile.ArgumentParser): the same one-line form
        rc = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and ERROR_LINE.match(lines[0]), err
        assert _tree(where) == before, "a refused command left files behind or changed one"
    else:
        assert rc == 0, (rc, err)
    return rc


@pytest.fixture()
def no_plots(monkeypatch):
    """The plots of size and report stubbed (matplotlib is not what is fuzzed)."""
    monkeypatch.setattr(sizing, "_plot_profiles", lambda pyplot, res, path: Path(path).write_bytes(b""))
    monkeypatch.setattr(sizing, "_plot_gear_scan", lambda pyplot, res, path: Path(path).write_bytes(b""))
    monkeypatch.setattr(report, "plot_run", lambda run, traces, out, case, plan: {})
    assert figures  # the real plot module stays importable


# --------------------------------------------------------------------------- simulate, size


@fuzz(30)
@given(job=mutations(TINY_JOB))
def test_fuzz_simulate_job(capsys, job):
    with workspace() as d:
        (d / "job.yaml").write_bytes(job)
        rc = outcome(capsys, simulate.main, [d / "job.yaml", "--engine", "inprocess", "--fast", "--no-report",
                                             "--no-progress", "--out", d / "out"], d)
        if rc == 0:
            assert (d / "out" / "summary.json").is_file() and (d / "out" / "bag" / "metadata.yaml").is_file()


@fuzz(30)
@given(robot=mutations(ROBOT_TEXT))
def test_fuzz_simulate_robot(capsys, robot):
    with workspace() as d:
        (d / "job.yaml").write_text(TINY_JOB)
        (d / "robot.yaml").write_bytes(robot)
        rc = outcome(capsys, simulate.main, [d / "job.yaml", "--engine", "inprocess", "--fast", "--no-report",
                                             "--no-progress", "--robot", d / "robot.yaml", "--out", d / "out"], d)
        if rc == 0:
            assert (d / "out" / "summary.json").is_file()


@fuzz(30)
@given(job=mutations(TINY_JOB), robot=st.one_of(st.none(), mutations(ROBOT_TEXT)),
       payload=st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True)))
def test_fuzz_size(capsys, no_plots, job, robot, payload):
    with workspace() as d:
        (d / "job.yaml").write_bytes(job)
        argv = [d / "job.yaml", "--out", d / "out"]
        if robot is not None:
            (d / "robot.yaml").write_bytes(robot)
            argv += ["--robot", d / "robot.yaml"]
        if payload is not None:
            argv += [f"--payload={payload!r}"]
        if outcome(capsys, sizing.main, argv, d) == 0:
            assert (d / "out" / "sizing.json").is_file()


# --------------------------------------------------------------------------- sweep (validation path)


@fuzz(40)
@given(spec=st.one_of(mutations(SPEC), mutations(RANDOM_SPEC)), job=st.one_of(st.just(TINY_JOB.encode()),
                                                                             mutations(TINY_JOB)))
def test_fuzz_sweep_spec(capsys, monkeypatch, spec, job):
    ran = []
    monkeypatch.setattr(sweep, "run_sweep", lambda spec, out, **k: ran.append(spec) or
                        {"executed": 0, "skipped": 0, "rows": [], "best": {}})
    with workspace() as d:
        (d / "job.yaml").write_bytes(job)
        (d / "spec.yaml").write_bytes(spec)
        before = _tree(d)
        rc = outcome(capsys, sweep.main, [d / "spec.yaml", "--out", d / "out", "--workers", "1"], d)
        if rc == 0:   # accepted: every run's robot and job loaded and planned
            (s,) = ran
            assert s.runs and all(isinstance(k, str) for k in s.keys)
            for values in s.runs[:3]:
                sweep.check_run(s, values)
            assert isinstance(s.keep_bags, bool) and s.settle_band_mm > 0
            shutil.rmtree(d / "out")
            assert _tree(d) == before
        else:
            assert not ran


# --------------------------------------------------------------------------- teach


NAMES = st.one_of(st.sampled_from(["p0", "p1", "new", "n" * 129, "n" * 128, "1bad", "a b", "", "x.y-z", "_"]),
                  st.text(max_size=20))
NUMBERS = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.integers(-1000, 1000)


@fuzz(40)
@given(job=st.one_of(st.none(), mutations(TINY_JOB)), name=NAMES,
       where=st.one_of(st.tuples(st.just("--joints"), *[NUMBERS] * 4),
                       st.tuples(st.just("--xyz"), *[NUMBERS] * 4)))
def test_fuzz_teach(capsys, job, name, where):
    if name.startswith("-") or "\x00" in name:
        name = "p_" + name.replace("\x00", "")
    with workspace() as d:
        path = d / "job.yaml"
        if job is not None:
            path.write_bytes(job)
        rc = outcome(capsys, teach.main, [path, name, where[0], *[repr(float(v)) for v in where[1:]]], d)
        if rc == 0:
            assert name in load_job(path).points
            assert sorted(p.name for p in d.iterdir()) == ["job.yaml"]   # no temporary file left


# --------------------------------------------------------------------------- report


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzzrun")
    (d / "job.yaml").write_text(TINY_JOB)
    run_compiled(d / "job.yaml", out_dir=d / "run", mode="averaged", progress=False)
    return d / "run"


def _files(run: Path) -> list[str]:
    return sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file())


@st.composite
def damage(draw, files: list[str]):
    """A list of (relative file, new bytes | None to delete) edits of a run directory."""
    edits = []
    for _ in range(draw(st.integers(1, 2))):
        f = draw(st.sampled_from(files))
        kind = draw(st.sampled_from(["cut", "flip", "replace", "delete", "text"]))
        edits.append((f, kind, draw(st.integers(0, 1 << 22)), draw(st.binary(max_size=40)),
                      draw(st.text(max_size=60))))
    return edits


def _apply(run: Path, edits) -> None:
    for f, kind, pos, blob, text in edits:
        p = run / f
        if not p.is_file():
            continue
        data = p.read_bytes()
        if kind == "cut":
            p.write_bytes(data[:pos % (len(data) + 1)])
        elif kind == "flip" and data:
            i = pos % len(data)
            p.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:])
        elif kind == "replace":
            p.write_bytes(blob)
        elif kind == "delete":
            p.unlink()
        else:
            p.write_text(text)


@fuzz(25)
@given(data=st.data())
def test_fuzz_report_damaged_run(capsys, no_plots, good_run, data):
    edits = data.draw(damage(_files(good_run)))
    with workspace() as d:
        run = d / "run"
        shutil.copytree(good_run, run)
        shutil.rmtree(run / "report", ignore_errors=True)
        _apply(run, edits)
        if outcome(capsys, report.main, [run], d) == 0:
            assert (run / "report" / "index.html").is_file()


# --------------------------------------------------------------------------- output locations


def _impossible(d: Path, kind: str) -> str:
    f = d / "a_file"
    f.write_text("x")
    return {"file": str(f), "below_file": str(f / "run"), "proc": "/proc/fuzz_run", "sys": "/sys/fuzz/run",
            "empty": "", "long": str(d / ("n" * 300)), "dev_null_below": "/dev/null/run",
            "proc_self": "/proc/self/fuzz"}[kind]


KINDS = ["file", "below_file", "proc", "sys", "empty", "long", "dev_null_below", "proc_self"]


@fuzz(16)
@given(kind=st.sampled_from(KINDS), command=st.sampled_from(["simulate", "size", "sweep"]))
def test_fuzz_impossible_output_locations(capsys, monkeypatch, no_plots, kind, command):
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: pytest.fail("a sweep ran on an impossible --out"))
    with workspace() as d:
        (d / "job.yaml").write_text(TINY_JOB)
        (d / "spec.yaml").write_text(SPEC)
        out = _impossible(d, kind)
        main, first = {"simulate": (simulate.main, [d / "job.yaml", "--engine", "inprocess", "--fast",
                                                    "--no-report", "--no-progress"]),
                       "size": (sizing.main, [d / "job.yaml"]), "sweep": (sweep.main, [d / "spec.yaml"])}[command]
        assert outcome(capsys, main, [*first, "--out", out], d) == 2

