"""Run report (scara_design.report): every plot exists, the HTML is self-contained, the analysis is right."""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from scara_common import msgfields as wire
from scara_common.kinematics import joint_to_counts
from scara_common.params import AXES, load_robot
from scara_common.records import PwmSchedule, Sensors, Setpoint, SpeedCommand
from scara_common.timebase import TICK_NS
from scara_design import figures, report, rundata
from scara_record import fastcdr
from scara_record.bag import BagWriter
from scara_ros.deadlines import DeadlineBook

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _synthetic_run(run_dir: Path, n_ticks: int = 960) -> dict:
    """A 0.2 s run bag: axis A follows q = 0.5 t^2 rad with a 1e-4 rad lag, one PWM pulse pattern."""
    p = load_robot()
    run_dir.mkdir(parents=True, exist_ok=True)
    truth = {}
    with BagWriter(run_dir / "bag") as bw:
        for k in range(n_ticks + 1):
            t = k * TICK_NS * 1e-9
            q_des = (0.5 * t * t, 0.0, 0.01, 0.0)
            qd_des = (t, 0.0, 0.0, 0.0)
            if k % 80 == 0:
                q_next = (0.5 * (t + 0.016) ** 2, 0.0, 0.01, 0.0)     # S_n: counts of q_des at the period's end
                sp = Setpoint(k, joint_to_counts(p, q_next, rounding="nearest"), 0.0, q_des, qd_des)
                bw.write(wire.encode_desired(sp))
                bw.write(wire.encode_setpoint(sp))
            bw.write(wire.encode_sensors(Sensors(k, joint_to_counts(p, (q_des[0] - 1e-4, 0.0, 0.01, 0.0)), (0,) * 4)))
            if k % 8 == 0:
                bw.write(wire.encode_speed_command(SpeedCommand(k, (100, 0, 0, 0), (100 * 10.0 / 2048, 0.0, 0.0, 0.0))))
            if k % 5 == 0:
                q = (q_des[0] - 1e-4, 0.0, 0.01, 0.0)
                bw.write(wire.encode_joint_states(k, q, qd_des, (0.0, 0.0, 0.0, 0.0)))
                bw.write(wire.encode_motor_states(k, (0.0,) * 4, (100 * t, 0.0, 0.0, 0.0), (0.1, 0.0, -0.05, 0.0)))
            # motor A +DCV for 50 us of the 200 us period: mean voltage 0.25 DCV
            bw.write(wire.encode_pwm(PwmSchedule(k, (0, 50_000, 100_000), ((0, 0, 0, 0), (1, 0, 0, 0), (0, 0, 0, 0)),
                                                 (0.3, 0.0, 0.0, 0.0))))
    import scara_main

    # the paper's Fig. 8 job (a copy): the report names the paper's figures
    (run_dir / "job.yaml").write_text((Path(scara_main.__file__).parent / "jobs" / "fig8.yaml").read_text())
    summary = {"final_tcp_error_mm": 0.01, "ticks": n_ticks,
               "faults": [{"time_s": 0.1, "unit": "servo", "axis": "A", "kind": "current_limit"}]}
    (run_dir / "summary.json").write_text(json.dumps(summary))
    truth["t_end"] = n_ticks * TICK_NS * 1e-9
    truth["params"] = p
    truth["bag"] = run_dir / "bag"
    return truth


class _Imgs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.refs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.srcs.append(a.get("src", ""))
        for key in ("href", "src"):
            if key in a and tag != "img":
                self.refs.append(a[key])


def _check_html(index: Path) -> list[str]:
    parser = _Imgs()
    parser.feed(index.read_text())
    for src in parser.srcs + parser.refs:
        if src.startswith("data:"):
            assert src.startswith("data:image/png;base64,")
            assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG_MAGIC)
        else:
            assert (index.parent / src).is_file(), f"dangling reference {src}"
    return parser.srcs


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    truth = _synthetic_run(run_dir)
    return run_dir, truth


def test_report_has_every_plot_and_self_contained_html(synthetic, plotted):
    run_dir, _ = synthetic
    index = plotted[3]                       # write_report(run_dir), drawn once for both tests
    assert index == run_dir / "report" / "index.html"
    for name in report.PLOTS:
        png = run_dir / "report" / f"{name}.png"
        assert png.is_file() and png.stat().st_size > 1000
        assert png.read_bytes()[:8] == PNG_MAGIC
    srcs = _check_html(index)
    assert len(srcs) == len(report.PLOTS)
    text = index.read_text()
    assert "current_limit" in text          # fault table
    assert "final_tcp_error_mm" in text      # summary table
    titles = _titles(run_dir)
    assert "Fig." not in titles["motor_torque"]     # Fig. 7 is the fig7 job's case only
    for name, fig in (("joint_position", "Fig. 8"), ("joint_velocity", "Fig. 8"), ("position_difference", "Fig. 9"),
                      ("velocity_difference", "Fig. 10"), ("tcp_error", "Fig. 11")):
        assert fig in titles[name], (name, titles[name])


def _titles(run_dir: Path) -> dict[str, str]:
    """The figure titles the report stores as PNG text (tEXt 'Title')."""
    out = {}
    for name in report.PLOTS:
        data = (run_dir / "report" / f"{name}.png").read_bytes()
        pos, title = 8, ""
        while pos < len(data):
            n = int.from_bytes(data[pos:pos + 4], "big")
            kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
            if kind == b"tEXt" and body.startswith(b"Title\0"):
                title = body[6:].decode("latin-1")
            pos += 12 + n
        out[name] = title
    return out


@pytest.fixture(scope="module")
def plotted(synthetic):
    """What each PNG of write_report shows: per axes, its lines (label, x, y) as drawn at savefig."""
    from matplotlib.figure import Figure

    run_dir, truth = synthetic
    shown: dict[str, list[Axes]] = {}
    real = Figure.savefig

    def savefig(fig, fname, *a, **k):
        shown[Path(fname).stem] = [
            Axes([(ln.get_label(), np.array(ln.get_xdata(), float), np.array(ln.get_ydata(), float))
                  for ln in ax.get_lines()], [t.get_text() for t in ax.texts]) for ax in fig.axes]
        return real(fig, fname, *a, **k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", savefig)
        index = report.write_report(run_dir)
    return shown, report.load_run(run_dir), truth, index


@dataclass
class Axes:
    """What one matplotlib axes showed: its lines (label, x, y) and its texts."""

    lines: list[tuple[str, np.ndarray, np.ndarray]]
    texts: list[str]


def _line(axes: Axes, label: str, prefix: bool = False):
    found = [(x, y) for lbl, x, y in axes.lines if lbl == label or (prefix and lbl.startswith(label))]
    assert len(found) == 1, (label, [lbl for lbl, _, _ in axes.lines])
    return found[0]


def _limit_shown(axes: Axes, value: float, label: str) -> None:
    """A +-limit is drawn (two horizontal lines at +-value) or named with its value in the off-scale note."""
    levels = {round(float(y[0]), 9) for _, x, y in axes.lines if len(y) == 2 and y[0] == y[1] and list(x) == [0, 1]}
    drawn = {round(value, 9), round(-value, 9)} <= levels
    noted = any(f"{label} +-{value:.4g}" in t for t in axes.texts)
    assert drawn != noted, (label, value, levels, axes.texts)          # one or the other, never lost


def test_every_plot_shows_the_quantity_it_names(plotted):
    """Each PNG is drawn from the run's data in the units its docstring names, with its limits (drawn
    near the signal, else noted with their value) and the fault on every time axis."""
    from scara_design.summary import summarize
    from scara_design.traces import load_traces

    shown, run, truth, _ = plotted
    p = truth["params"]
    assert set(shown) == set(report.PLOTS)
    deg = 180.0 / math.pi
    kt = p.motor_array("kt_Nm_per_A")
    torque = (0.1, 0.0, -0.05, 0.0)
    for i, axes in enumerate(shown["motor_torque"]):
        x, y = _line(axes, f"{AXES[i]} motor torque")
        np.testing.assert_array_equal(x, run.t_motor)
        np.testing.assert_allclose(y, torque[i])                            # K_t I_a as recorded
        _limit_shown(axes, p.motors[i].rated_torque_Nm, "rated")
        _limit_shown(axes, p.drive.current_limit_A[i] * kt[i], "peak capacity (current limit x $K_t$)")
    for i, axes in enumerate(shown["motor_current"]):
        np.testing.assert_allclose(_line(axes, f"{AXES[i]} current")[1], torque[i] / kt[i])
        _limit_shown(axes, p.drive.current_limit_A[i], "current limit")
    # only the moving axis A; positions in deg
    (axes,) = shown["joint_position"]
    np.testing.assert_allclose(_line(axes, "actual")[1], run.q[:, 0] * deg)
    x, y = _line(axes, "desired (16 ms samples)")
    np.testing.assert_allclose(x, run.t_des)
    np.testing.assert_allclose(y, 0.5 * run.t_des**2 * deg)
    (axes,) = shown["joint_velocity"]
    np.testing.assert_allclose(_line(axes, "actual")[1], run.t_joint * deg)          # qd = t rad/s
    # the following error r_k - counts(k) in counts at the axis samples; its maximum is summary.json's
    (axes,) = [a for a in shown["position_difference"] if a.lines]
    traces = load_traces(truth["bag"], p)
    x, y = _line(axes, "A: $r_k$ - counts(k)", prefix=True)
    np.testing.assert_allclose(x, traces.t_fe)
    np.testing.assert_array_equal(y, traces.fe_counts[:, 0])
    fe_max = summarize(truth["bag"].parent, "inprocess", None, 1.0, params=p, write=False)[
        "max_following_error_pulses"]["A"]
    assert fe_max > 0 and abs(y).max() == fe_max
    _, y = _line(axes, f"max |.| = {fe_max} counts", prefix=True)
    assert abs(y[0]) == fe_max
    (axes,) = shown["velocity_difference"]
    np.testing.assert_allclose(_line(axes, "A desired - actual", prefix=True)[1], 0.0, atol=1e-9)
    err = rundata.tcp_error_mm(run)
    for k, axes in enumerate(shown["tcp_error"][:2]):
        np.testing.assert_allclose(_line(axes, f"{'XY'[k]} error")[1], err[:, k])
    bus = p.drive.bus_voltage_V
    for i, axes in enumerate(shown["supply_voltage"]):
        _, v = _line(axes, f"{AXES[i]} mean voltage (V)")
        _, d = _line(axes, "commanded duty x DCV (V)")
        np.testing.assert_allclose(v, 0.25 * bus if i == 0 else 0.0)       # 50 us of +DCV per 200 us
        np.testing.assert_allclose(d, 0.3 * bus if i == 0 else 0.0)
        _limit_shown(axes, bus, "DCV")
    vmax = p.drive.speed_command_vmax_V
    left = shown["speed_command"][0::2]                                      # 4 x 2 grid: command | difference
    for i, axes in enumerate(left):
        wmax = p.motors[i].max_speed_rad_s
        x, y = _line(axes, "speed command")
        np.testing.assert_allclose(x, run.t_cmd)
        np.testing.assert_allclose(y, (100 * 10.0 / 2048 if i == 0 else 0.0) / vmax * wmax)
        np.testing.assert_allclose(_line(axes, "motor speed (1 ms)")[1], 100 * run.t_motor if i == 0 else 0.0)
        _limit_shown(axes, wmax, "max speed (D/A full scale)")
    # the summary's fault (0.1 s) is marked on every time axis of every plot
    for name, figure in shown.items():
        for axes in figure:
            if axes.lines:
                assert any(len(x) == 2 and list(x) == [0.1, 0.1] for _, x, _ in axes.lines), name


def test_html_embeds_the_pngs_and_tabulates_summary_and_faults(plotted):
    _, _, _, index = plotted
    text = index.read_text()
    parser = _Imgs()
    parser.feed(text)
    pngs = [base64.b64decode(src.split(",", 1)[1]) for src in parser.srcs]
    assert pngs == [(index.parent / f"{name}.png").read_bytes() for name in report.PLOTS]   # each plot, in order
    assert "<td>final_tcp_error_mm</td><td>0.01</td>" in text and "<td>ticks</td><td>960</td>" in text
    assert "<td>current_limit</td>" in text and "<td>0.1</td>" in text    # the fault row


def test_loaded_run_values(synthetic):
    run_dir, truth = synthetic
    run = rundata.load_run(run_dir)
    p = truth["params"]
    assert len(run.t_joint) == 193 and len(run.t_des) == 13 and len(run.t_pwm) == 961
    # mean voltage of a 50 us +DCV pulse in a 200 us period
    assert np.allclose(run.v_mean[:, 0], 0.25 * p.drive.bus_voltage_V)
    assert np.allclose(run.v_mean[:, 1:], 0.0)
    # desired q = t^2 / 2 with qd = t: Hermite interpolation is exact for a quadratic
    q_des, qd_des = rundata.desired_at(run, run.t_joint)
    assert np.allclose(q_des[:, 0] - run.q[:, 0], 1e-4, atol=1e-12)
    assert np.allclose(qd_des[:, 0], run.t_joint, atol=1e-12)
    # tcp error of a pure A lag of 1e-4 rad at theta2 = 0: |e| = (a1 + a2) * 1e-4 (small angle)
    err = rundata.tcp_error_mm(run)
    r = (p.a1_m + p.a2_m) * 1e3
    theta = run.q_des[-1, 0]
    assert math.isclose(np.hypot(*err[-1]), 2 * r * math.sin(0.5e-4), rel_tol=1e-6)
    assert math.isclose(err[-1, 1], r * (math.sin(theta) - math.sin(theta - 1e-4)), rel_tol=1e-6)
    assert rundata.moving_axes(run) == [0]


def test_hermite_reproduces_cubic():
    tk = np.array([0.0, 0.5, 1.3, 2.0])
    f = lambda t: 2 * t**3 - t**2 + 0.5 * t - 1  # noqa: E731
    df = lambda t: 6 * t**2 - 2 * t + 0.5  # noqa: E731
    t = np.linspace(-0.2, 2.4, 57)
    got = rundata.hermite(t, tk, f(tk), df(tk))
    tc = np.clip(t, 0.0, 2.0)
    assert np.allclose(got, f(tc), atol=1e-12)


def test_report_of_an_engine_run(tmp_path):
    """A short in-process run (averaged PWM, 2 deg A move): every plot, HTML self-contained."""
    from scara_engine.inprocess import run_inprocess

    job = tmp_path / "short.yaml"
    job.write_text("job: short\npoints:\n  p0: {joints: [0.0, 30.0, 10.0, 0.0]}\n"
                   "  p1: {joints: [2.0, 30.0, 10.0, 0.0]}\nstart: p0\n"
                   "motions:\n  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 1.0}\nsettle: 0.05\n")
    from scara_design.summary import summarize_run

    run_dir = tmp_path / "run"
    summarize_run(run_inprocess(job, out_dir=run_dir, mode="averaged", progress=False))
    index = report.write_report(run_dir)
    for name in report.PLOTS:
        png = run_dir / "report" / f"{name}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 1000
    assert len(_check_html(index)) == len(report.PLOTS)
    run = rundata.load_run(run_dir)
    assert rundata.moving_axes(run) == [0]
    _check_verdicts_and_paths(run_dir, index)
    assert len(run.t_pwm) >= 5 * (len(run.t_joint) - 1)  # one schedule per 0.2 ms tick
    # the averaged plant applies exactly the schedule's mean voltage; it stays within the bus
    assert abs(run.v_mean).max() <= run.params.drive.bus_voltage_V
    # the raw-CDR fast path of /scara/pwm gives what the generic decoder gives, value for value
    calls = []
    real = fastcdr.pwm_from_bytes
    counting = lambda data: calls.append(1) or real(data)  # noqa: E731
    try:
        fastcdr.pwm_from_bytes = counting
        fast = rundata.load_run(run_dir)
        fastcdr.pwm_from_bytes = lambda data: None     # every message through wire.decode_pwm
        generic = rundata.load_run(run_dir)
    finally:
        fastcdr.pwm_from_bytes = real
    assert len(calls) == len(fast.t_pwm) > 0
    for name in ("t_pwm", "duty", "v_mean", "t_cmd", "cmd_volts", "q"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(generic, name))


def _check_verdicts_and_paths(run_dir: Path, index: Path) -> None:
    """verdicts.json repeats summary.json's numbers; the Fig. 9 trace peaks at the table's following
    error; the page shows no absolute path of this machine; a non-paper job names no paper figure."""
    from scara_design.traces import load_traces

    s = json.loads((run_dir / "summary.json").read_text())
    v = json.loads((run_dir / "report" / "verdicts.json").read_text())
    rows = {r["name"]: r["axes"] for r in v["rows"]}
    for a in ("A", "B", "Z", "W"):
        assert rows["peak torque"][a]["value"] == s["peak_motor_torque_nm"][a]
        assert rows["RMS torque"][a]["value"] == s["rms_motor_torque_nm"][a]
        assert rows["RMS torque"][a]["limit"] == s["rated_motor_torque_nm"][a]
        assert rows["following error"][a]["value"] == s["max_following_error_pulses"][a]
    assert v["final_tcp_error"]["value"] == s["final_tcp_error_mm"]
    run = rundata.load_run(run_dir)
    tr = load_traces(run_dir / "bag", run.params)
    assert list(np.abs(tr.fe_counts).max(axis=0)) == [s["max_following_error_pulses"][a] for a in "ABZW"]
    text = index.read_text()
    assert str(run_dir) not in text and str(run_dir.parent) not in text and "/work/" not in text
    assert report.paper_case(run_dir, s) is None
    assert all(t and "Fig." not in t for t in _titles(run_dir).values())


def test_paper_case_is_recognised_by_the_job_content(tmp_path):
    import scara_main

    jobs = Path(scara_main.__file__).parent / "jobs"
    (tmp_path / "job.yaml").write_text("# a copy under another name\n" + (jobs / "fig8.yaml").read_text())
    assert report.paper_case(tmp_path, {}) == "fig8"
    assert report.paper_case(tmp_path, {"job": str(jobs / "fig7.yaml")}) == "fig8"   # the run dir's copy wins
    (tmp_path / "job.yaml").unlink()
    assert report.paper_case(tmp_path, {"job": str(jobs / "fig7.yaml")}) == "fig7"
    edited = (jobs / "fig8.yaml").read_text().replace("speed: 90", "speed: 80")
    (tmp_path / "job.yaml").write_text(edited)
    assert report.paper_case(tmp_path, {}) is None


def test_a_real_time_run_gets_its_deadline_slack_histogram_per_link(tmp_path):
    """figures.deadline_slack draws summary.json ``realtime``: one panel per link, its bins and its misses."""
    book = DeadlineBook(["servo.speed_command", "plant.pwm"])
    for stamp in range(0, 800, 8):
        book.arrived("servo.speed_command", stamp, t=stamp * 1e-4)
        book.used("servo.speed_command", stamp, True, t_exec=stamp * 1e-4 + 300e-6)
    book.used("plant.pwm", 5, False, t_exec=1.0)
    rt = {"rtf_requested": 1.0, "rtf_achieved": 0.999, "misses": 1, "due": 101, "links": book.summary()}
    path = tmp_path / "deadline_slack.png"
    pyplot = figures.plt()
    figures.deadline_slack(pyplot, rt, path)
    pyplot.close("all")
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and b"misses 1 / 101" in data     # the title is the PNG's text
    hist = rt["links"]["servo.speed_command"]["slack_hist"]["counts"]
    assert sum(hist) == 100 and hist[5] == 100                     # all in [200, 400) us
