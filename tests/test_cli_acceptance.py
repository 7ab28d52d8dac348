"""User-acceptance regressions of the command-line tools: a bad input a user plausibly makes gives
one ``error: ...`` line and exit status 2, never a traceback (README "bad input exits 2")."""

from __future__ import annotations

import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
JOBS = ROOT / "ros2_ws" / "src" / "scara_main" / "scara_main" / "jobs"
FIG8 = JOBS / "fig8.yaml"


def _err_only(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- scripts/size


@pytest.mark.parametrize(("args", "words"), [
    ([str(FIG8), "--payload", "5"], ("payload 5.0 kg", "4.0 kg")),
    ([str(FIG8), "--payload", "-1"], ("--payload", ">= 0")),
    (["/nonexistent/job.yaml"], ("/nonexistent/job.yaml", "cannot read")),
    ([str(JOBS)], ("is a directory",)),
    ([str(FIG8), "--robot", "/nonexistent/robot.yaml"], ("/nonexistent/robot.yaml", "cannot read")),
])
def test_size_bad_input_exits_2_with_message(tmp_path, capsys, args, words):
    from scara_design.sizing import main

    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    err = _err_only(capsys)
    assert err.startswith("error: ") and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()


def test_size_job_with_speed_150_names_the_line(tmp_path, capsys):
    from scara_design.sizing import main

    job = tmp_path / "fast.yaml"
    job.write_text(FIG8.read_text().replace("speed: 90", "speed: 150"))
    assert main([str(job), "--out", str(tmp_path / "out")]) == 2
    err = _err_only(capsys)
    assert "motions[0].speed" in err and "150" in err


def test_size_help_names_the_job_robot_default(capsys):
    from scara_design.sizing import main

    with pytest.raises(SystemExit):
        main(["--help"])
    assert "the job's robot" in capsys.readouterr().out


# ---------------------------------------------------------------- scripts/sweep


def _spec(tmp_path: Path, **over) -> Path:
    d = {"job": str(FIG8), "robot": None, "mode": "averaged",
         "grid": {"gains_si.speed_kp_A_s_per_rad[0]": [0.5], "speed_pct": [60]}}
    d.update(over)
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


@pytest.mark.parametrize(("over", "words"), [
    ({"grid": {"gains_si.speed_kp_A_per_rad[0]": [0.5]}}, ("no key 'speed_kp_A_per_rad'",)),
    ({"grid": {"motor.A": ["alt_999W"]}}, ("alt_999W", "not in the catalog")),
    ({"grdi": {"speed_pct": [60]}}, ("unknown key", "grdi")),
    ({"job": "/nonexistent/job.yaml"}, ("/nonexistent/job.yaml", "not a file")),
    ({"job": str(JOBS)}, (str(JOBS), "not a file")),
])
def test_sweep_bad_spec_exits_2_before_any_run(tmp_path, capsys, over, words):
    from scara_design.sweep import main

    spec = _spec(tmp_path, **over)
    if "grdi" in over:
        raw = yaml.safe_load(spec.read_text())
        raw.pop("grid")
        spec.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 2
    err = _err_only(capsys)
    assert err.startswith(f"error: {spec}:") and all(w in err for w in words), err
    assert not out.exists()


def test_sweep_missing_spec_and_bad_workers(tmp_path, capsys):
    from scara_design.sweep import main

    assert main([str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read: No such file" in _err_only(capsys)
    assert main([str(_spec(tmp_path)), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "error: --workers: must be >= 1" in capsys.readouterr().err


def test_sweep_whose_runs_cannot_run_exits_2_before_any_run(tmp_path, capsys):
    """Every run's job and robot are checked before the first starts (docs/design_tools.md)."""
    from scara_design.sweep import main

    spec = _spec(tmp_path, grid={"speed_pct": [60, 150]})   # the second run's setting is refused
    out = tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "1"]) == 2
    err = _err_only(capsys)
    assert err.startswith(f"error: {spec}: run {{speed_pct=150}}: ") and "(0, 100]" in err, err
    assert not out.exists()


# ---------------------------------------------------------------- scripts/report


def test_report_of_a_missing_or_empty_run_dir_exits_2(tmp_path, capsys):
    from scara_design.report import main

    assert main([str(tmp_path / "nope")]) == 2
    assert "no such directory" in _err_only(capsys)
    assert main([str(tmp_path)]) == 2
    assert "holds no recorded bag" in _err_only(capsys)
    assert not (tmp_path / "report").exists()


# ---------------------------------------------------------------- scripts/simulate


def test_simulate_job_path_that_is_a_directory(capsys):
    from scara_bringup.cli import main

    assert main([str(JOBS), "--engine", "inprocess", "--no-progress"]) == 2
    err = _err_only(capsys)
    assert "is a directory, not a job file" in err and "no such" not in err


# ---------------------------------------------------------------- scripts/teach


def test_teach_into_a_directory_or_a_missing_directory(tmp_path, capsys):
    from scara_main.teach import main

    assert main([str(tmp_path), "p", "--joints", "0", "0", "0", "0"]) == 2
    assert "is a directory, not a job file" in _err_only(capsys)
    target = tmp_path / "nodir" / "job.yaml"
    assert main([str(target), "p", "--joints", "0", "0", "0", "0"]) == 2
    err = _err_only(capsys)
    assert f"directory {target.parent} does not exist" in err and ".job.yaml." not in err  # no temp name
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- scripts/record


def test_record_help_explains_out_and_topics():
    r = subprocess.run([str(ROOT / "scripts" / "record"), "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0
    assert "--out DIR" in r.stdout and "Ctrl-C" in r.stdout and "default: every contract topic" in r.stdout


# ---------------------------------------------------------------- scripts/run-node (start-up wait)


def test_wait_subscribers_after_sigint_is_a_clean_shutdown():
    """SIGINT during the start-up wait shuts the context down: rclpy's graph query then raises
    RCLError; the node must stop as on any other SIGINT (exit 0), not report a FATAL error."""
    from rclpy.executors import ExternalShutdownException
    from scara_ros.host import Host

    class RCLError(RuntimeError):
        pass

    def query(topic):
        raise RCLError("rcl node's context is invalid")

    node = SimpleNamespace(p={"start_timeout_s": 1.0, "record": True}, get_name=lambda: "n",
                           context=SimpleNamespace(ok=lambda: False), get_subscriptions_info_by_topic=query)
    host = SimpleNamespace(_pubs={("n", "/t"): None}, _need={"/t": ("scara_plant",)})
    with pytest.raises(ExternalShutdownException):
        Host.wait_subscribers(host, node, "/t")
    # a live context keeps the original error
    node.context = SimpleNamespace(ok=lambda: True)
    with pytest.raises(RCLError):
        Host.wait_subscribers(host, node, "/t")
