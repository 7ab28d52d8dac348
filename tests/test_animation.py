"""The arm in motion (scara_design.animation): frames placed by the robot's kinematics, a page that
needs no network, and, in a real headless browser, the drawn arm at the positions forward
kinematics gives for the recorded joints."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from scara_common.kinematics import forward_kinematics
from scara_design import animation, report, rundata

# every joint moves, so a wrong link, angle sum or Z/W mapping shows
JOB = """\
job: anim
points:
  p0: {joints: [0.0, 30.0, 10.0, 0.0]}
  p1: {joints: [25.0, -20.0, 40.0, 60.0]}
start: p0
motions:
  - {type: ptp, to: p1, speed: 100, accel: 100, payload: 1.0}
settle: 0.03
"""
TOL_MM = 0.01   # the page carries positions rounded to 1 um


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from scara_design.summary import summarize_run
    from scara_engine.inprocess import run_inprocess

    d = tmp_path_factory.mktemp("anim")
    (d / "anim.yaml").write_text(JOB)
    summarize_run(run_inprocess(d / "anim.yaml", out_dir=d / "run", mode="averaged", progress=False))
    report.write_report(d / "run")
    return d / "run"


def _expected_mm(params, q) -> tuple[float, float, float, float]:
    """Elbow and tool (x, y) in mm: the elbow from link 1 alone, the tool from forward_kinematics."""
    x, y, _, _ = forward_kinematics(params, q)
    return (params.a1_m * math.cos(q[0]) * 1e3, params.a1_m * math.sin(q[0]) * 1e3, x * 1e3, y * 1e3)


def test_frames_follow_forward_kinematics_of_the_recorded_joints(run_dir):
    run = rundata.load_run(run_dir)
    d = animation.animation_frames(run, max_frames=50)
    n = len(d["t"])
    assert 45 <= n <= 51 and d["t"][-1] == pytest.approx(run.t_joint[-1])   # the last sample is a frame
    for k in range(n):
        i = int(np.argmin(np.abs(run.t_joint - d["t"][k])))
        assert run.t_joint[i] == pytest.approx(d["t"][k], abs=1e-9)
        q = run.q[i]
        assert d["act"][k] == pytest.approx(_expected_mm(run.params, q), abs=2e-3)
        assert d["z"][k] == pytest.approx(q[2] * 1e3, abs=1e-3)
        assert d["joints"][k][3] == pytest.approx(math.degrees(q[3]), abs=1e-3)
        assert d["yaw"][k] == pytest.approx(math.degrees(q[0] + q[1] + q[3]), abs=1e-3)
    # the desired arm ends on the target, the actual one within the settle error
    assert d["des"][-1] == pytest.approx(_expected_mm(run.params, run.q_des[-1]), abs=2e-3)
    assert d["a1"] == pytest.approx(run.params.a1_m * 1e3) and d["a2"] == pytest.approx(run.params.a2_m * 1e3)


class _Refs(HTMLParser):
    """Every reference a page could fetch, and the attributes of the elements with an id."""

    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.by_id: dict[str, dict[str, str]] = {}
        self._text_of: str | None = None
        self.text: dict[str, str] = {}

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        for key in ("src", "href", "data", "poster", "xlink:href"):
            if key in a:
                self.refs.append(a[key])
        if tag == "link":
            self.refs.append(a.get("href", "<link>"))
        if "id" in a:
            self.by_id[a["id"]] = a
            self._text_of = a["id"]

    def handle_data(self, data):
        if self._text_of:
            self.text[self._text_of] = self.text.get(self._text_of, "") + data

    def handle_endtag(self, tag):
        self._text_of = None


def test_page_is_self_contained(run_dir):
    text = (run_dir / "report" / "index.html").read_text()
    parser = _Refs()
    parser.feed(text)
    assert all(r.startswith("data:") for r in parser.refs), [r[:60] for r in parser.refs if not r.startswith("data:")]
    assert "url(" not in text and "@import" not in text and "http://" not in text.replace(
        'xmlns="http://www.w3.org/2000/svg"', "")
    for id_ in ("scara-top", "link1", "link2", "tool", "yaw", "zbar", "trace_act", "trace_des", "slider", "play"):
        assert id_ in parser.by_id, id_


def _browser() -> str | None:
    for name in (os.environ.get("SCARA_BROWSER"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _dump_dom(browser: str, url: str, profile: Path, extra: tuple[str, ...] = ()) -> str:
    """The page's DOM after its scripts ran, from a headless browser with no network (bounded, killed by PID)."""
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
           "--proxy-server=http://127.0.0.1:9", *extra, "--dump-dom", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)
    assert proc.returncode == 0, f"browser exit {proc.returncode}"
    return out.decode()


def _drawn(dom: str) -> tuple[int, float, dict[str, dict[str, str]], str]:
    parser = _Refs()
    parser.feed(dom)
    svg = parser.by_id["scara-top"]
    return int(svg["data-frame"]), float(svg["data-t"]), parser.by_id, parser.text.get("scara-readout", "")


def _check_drawn(run, k_expect: int | None, dom: str) -> int:
    k, t, el, readout = _drawn(dom)
    if k_expect is not None:
        assert k == k_expect
    i = int(np.argmin(np.abs(run.t_joint - t)))
    assert run.t_joint[i] == pytest.approx(t, abs=1e-9), "the drawn frame is a recorded sample"
    ex, ey, tx, ty = _expected_mm(run.params, run.q[i])
    f = lambda e, a: float(el[e][a])  # noqa: E731
    assert (f("link1", "x1"), f("link1", "y1")) == pytest.approx((0.0, 0.0), abs=TOL_MM)
    assert (f("link1", "x2"), f("link1", "y2")) == pytest.approx((ex, ey), abs=TOL_MM)
    assert (f("link2", "x1"), f("link2", "y1"), f("link2", "x2"), f("link2", "y2")) == pytest.approx(
        (ex, ey, tx, ty), abs=TOL_MM)
    assert (f("tool", "cx"), f("tool", "cy")) == pytest.approx((tx, ty), abs=TOL_MM)
    yaw = math.atan2(f("yaw", "y2") - f("yaw", "y1"), f("yaw", "x2") - f("yaw", "x1"))
    assert math.remainder(yaw - (run.q[i, 0] + run.q[i, 1] + run.q[i, 3]), 2 * math.pi) == pytest.approx(0, abs=1e-4)
    z0 = run.params.joints[2].lower * 1e3
    assert f("zbar", "height") == pytest.approx(run.q[i, 2] * 1e3 - z0, abs=1e-3)
    assert int(el["slider"]["value"]) == k
    assert f"t = {t:.4f} s" in readout and f"frame {k} /" in readout
    return k


def test_browser_draws_the_arm_at_forward_kinematics(run_dir, tmp_path):
    browser = _browser()
    if browser is None:
        pytest.skip("no headless browser (chromium) on this machine: apt-get install chromium, or set SCARA_BROWSER")
    run = rundata.load_run(run_dir)
    url = (run_dir / "report" / "index.html").resolve().as_uri()
    n = len(animation.animation_frames(run)["t"])
    for k in (0, n // 3, n - 1):
        _check_drawn(run, k, _dump_dom(browser, f"{url}#frame={k}", tmp_path / f"p{k}"))
    # playing advances the frames by the clock (virtual time) and keeps drawing them from the data
    dom = _dump_dom(browser, f"{url}#play", tmp_path / "play", ("--virtual-time-budget=1500",))
    assert _check_drawn(run, None, dom) > 0
