"""Wall-clock watchdogs of the plant and servo nodes (docs/faults.md, "Watchdogs in the graph").

Unit part (no ROS): :class:`scara_ros.watchdog.WallWatchdog` on a fake clock and
``Lockstep.drop``. Graph part: a node SIGSTOPped mid-run (``run_ros`` in a thread, own
ROS_DOMAIN_ID, bounded waits, everything killed by PID at teardown):

- servo stopped -> the plant waits for /scara/pwm k, trips after its (default) timeout (bridges
  off), blocked in rcl_wait meanwhile, the trip is in the bag's /diagnostics and in summary.json,
  then the launcher stops the run naming the servo as stalled;
- axis stopped -> the servo waits for the speed command, disables (PWM off) after its (default)
  timeout and runs on with zero output to the end of the run, the plant does not trip, the
  launcher names the axis;
- servo stopped, then continued after the plant tripped -> its late PWMs are applied with the
  bridges off (the motors brake) and the run completes.

These runs use the nodes' default watchdog timeouts and the launcher's default stall timeout (the
documented defaults are what they check), except the last (a short plant timeout, no servo one).
Timing bounds follow from the ordering servo < plant < stall, not from the machine's speed.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from rosbags.rosbag2 import Reader
from scara_bringup.launcher import PIDS_FILE, STALL_TIMEOUT_S, run_ros
from scara_common import msgfields as wire
from scara_common import records as c
from scara_common.composition import Runner
from scara_common.faults import faults_from_status
from scara_common.params import load_robot
from scara_common.schedule import Input, Output, Schedule
from scara_common.timebase import TICK_NS
from scara_record import cdr as messages
from scara_ros.watchdog import PLANT_TIMEOUT_S, SERVO_TIMEOUT_S, WallWatchdog, check_timeout

SHORT = Path(__file__).parent / "data" / "ros_short.yaml"
SERVO_S, PLANT_S, STALL_S = SERVO_TIMEOUT_S, PLANT_TIMEOUT_S, STALL_TIMEOUT_S   # the defaults: servo < plant < stall


# ------------------------------------------------------------------ WallWatchdog (fake clock)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_wall_watchdog_trips_once_after_the_timeout_of_the_awaited_tick():
    clk = FakeClock()
    wd = WallWatchdog(2.0, "plant", what="pwm", clock=clk)
    wd.watch(7)
    clk.t += 10.0
    assert wd.check() is None and wd.deadline() is None          # not armed: start-up never counts
    wd.arm()
    wd.watch(8)                                                   # a new tick restarts the clock
    assert wd.deadline() == pytest.approx(clk.t + 2.0)
    clk.t += 1.9
    assert wd.check() is None
    wd.watch(8)                                                   # same tick: the clock keeps running
    clk.t += 0.2
    f = wd.check()
    assert f is not None and (f.unit, f.axis, f.kind, f.tick) == ("plant", None, "watchdog", 8)
    v = dict(f.values)
    assert v["timeout_s"] == "2" and v["waiting_for_tick"] == "8" and float(v["pwm_wait_s"]) == pytest.approx(2.1)
    assert wd.check() is None and wd.deadline() is None          # latched: reported once


def test_wall_watchdog_does_not_run_while_not_waiting_and_zero_disables():
    clk = FakeClock()
    wd = WallWatchdog(1.0, "servo", what="speed command", clock=clk)
    wd.arm()
    wd.watch(3)
    clk.t += 0.9
    wd.watch(None)                    # the command came in: not waiting any more
    clk.t += 5.0
    assert wd.check() is None
    wd.watch(4)
    clk.t += 0.99
    assert wd.check() is None
    clk.t += 0.02
    assert dict(wd.check().values)["speed_command_wait_s"] == "1.010"
    off = WallWatchdog(0.0, "servo", clock=clk)
    off.arm()
    off.watch(1)
    clk.t += 1e6
    assert not off.enabled and off.deadline() is None and off.check() is None


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_wall_watchdog_refuses_bad_timeouts(bad):
    assert check_timeout(bad) is not None
    with pytest.raises(ValueError, match="timeout_s"):
        WallWatchdog(bad, "plant")
    assert check_timeout(0.0) is None and check_timeout(2.0) is None


def test_dropping_an_input_runs_on_without_it():
    sched = Schedule("servo", "n", 1, (Input("sensors", "/s"), Input("speed", "/c", hold=8, when=(5,))),
                     (Output("/p", 1),), "/p", diagnostics=False)
    seen = []
    block = SimpleNamespace(SCHEDULE=sched, faults=[], disabled_by=None, status=dict,
                            io=lambda k, inp: seen.append((k, dict(inp))) or [])
    r = Runner([block], lambda *a: None)
    r.offer("/c", 0, "s0")
    for k in range(6):
        r.offer("/s", k, k)
    r.pump()
    assert [k for k, _ in seen] == [0, 1, 2, 3, 4, 5]
    for k in range(6, 11):
        r.offer("/s", k, k)
    r.pump()
    assert r.missing() == [("/c", 8)]                       # tick 10 needs speed 8
    r.drop_input("servo", "speed")
    assert r.missing() == [] and r.offer("/c", 8, "late") is False
    r.pump()
    assert seen[-1] == (10, {"sensors": 10})
    with pytest.raises(KeyError, match="no input"):
        r.drop_input("servo", "nothing")


# ------------------------------------------------------------------ the graph


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (ProcessLookupError, OSError):
        return False


def _main_thread(pid: int) -> tuple[float, int]:
    """(CPU s, context switches) of a process's main thread (the one spinning the wait set), from /proc."""
    task = Path(f"/proc/{pid}/task/{pid}")
    f = (task / "stat").read_text().rsplit(")", 1)[1].split()
    status = dict(line.split(":", 1) for line in (task / "status").read_text().splitlines() if ":" in line)
    switches = int(status["voluntary_ctxt_switches"]) + int(status["nonvoluntary_ctxt_switches"])
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK"), switches


@pytest.fixture
def long_job(tmp_path) -> Path:
    """ros_short with a 20 s settle: still running whenever a test stops a node."""
    job = tmp_path / "long.yaml"
    job.write_text(SHORT.read_text().replace("settle: 0.05", "settle: 20.0"))
    return job


class Run:
    """run_ros in a thread; ``pids()`` once the graph passed a tick; every PID killed at teardown."""

    def __init__(self, job: Path, out: Path, **kw) -> None:
        self.out, self.result, self.error = out, None, None
        self._pids: dict[str, int] = {}

        def go() -> None:
            try:
                self.result = run_ros(job, None, out, progress=False, timeout_s=120, handle_signals=False, **kw)
            except BaseException as exc:  # noqa: BLE001 - reported by join()
                self.error = exc

        self.thread = threading.Thread(target=go, daemon=True)
        self.thread.start()

    def pids(self, tick: int, timeout_s: float = 90.0) -> dict[str, int]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.thread.is_alive():
            try:
                prog = json.loads((self.out / "recorder_progress.json").read_text())
                if prog["clock_tick"] >= tick and (self.out / PIDS_FILE).exists():
                    self._pids = json.loads((self.out / PIDS_FILE).read_text())
                    return self._pids
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        pytest.fail(f"no /clock tick {tick} within {timeout_s} s ({self.error or self.result})")

    def join(self, timeout_s: float = 60.0):
        self.thread.join(timeout_s)
        assert not self.thread.is_alive(), "run_ros did not return"
        assert self.error is None, self.error
        return self.result

    def kill(self) -> None:
        for pid in self._pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGCONT)
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def runs():
    started: list[Run] = []
    yield started
    for r in started:
        r.kill()
        r.thread.join(30)


def _bag(bag: Path) -> tuple[dict[str, list[int]], list[tuple[int, object]], list[tuple[int, object]]]:
    """(ticks per topic, [(tick, DiagnosticStatus)], [(tick, pwm message)])."""
    ts = messages.typestore()
    ticks: dict[str, list[int]] = {}
    diags, pwm = [], []
    with Reader(bag) as r:
        for conn, t, raw in r.messages():
            ticks.setdefault(conn.topic, []).append(t // TICK_NS)
            if conn.topic == c.TOPIC_DIAGNOSTICS:
                diags += [(t // TICK_NS, st) for st in ts.deserialize_cdr(raw, conn.msgtype).status]
            elif conn.topic == c.TOPIC_PWM:
                pwm.append((t // TICK_NS, ts.deserialize_cdr(raw, conn.msgtype)))
    return ticks, diags, pwm


def _watchdog_statuses(diags, name: str) -> list[tuple[int, object, object]]:
    """(stamp tick, status, fault) of every ERROR status of ``name`` holding a watchdog fault."""
    out = []
    for tick, st in diags:
        if st.name != name or st.level != wire.LEVEL_ERROR:
            continue
        for f in faults_from_status([(v.key, v.value) for v in st.values]):
            if f.kind == "watchdog":
                out.append((tick, st, f))
    return out


@pytest.mark.ros
def test_stopped_servo_trips_the_plant_watchdog_then_the_launcher_names_the_servo(runs, long_job, tmp_path):
    run = Run(long_job, tmp_path / "run")
    runs.append(run)
    pids = run.pids(300)
    os.kill(pids["servo"], signal.SIGSTOP)
    t_stop = time.monotonic()
    cpu0, sw0 = _main_thread(pids["plant"])
    time.sleep(PLANT_S + 1.0)              # the plant waited, tripped, and waits on (stall at PLANT_S + STALL_S)
    cpu1, sw1 = _main_thread(pids["plant"])
    waited = time.monotonic() - t_stop
    res = run.join(STALL_S + 60.0)
    assert res.returncode == 1 and res.failed_node == "servo", res.message
    assert "stalled" in res.message
    assert not [n for n, pid in pids.items() if _alive(pid)]
    # blocked in rcl_wait, woken by its deadline and the 1 s wake period: a handful of wakeups and almost
    # no CPU. A polling loop wakes ~1000 times a second; a spinning one burns CPU or, starved on loaded
    # cores, is preempted hundreds of times a second.
    assert sw1 - sw0 < 100 and cpu1 - cpu0 < 0.05 * waited, (sw1 - sw0, cpu1 - cpu0, waited)

    ticks, diags, _ = _bag(res.bag)
    trips = _watchdog_statuses(diags, "scara_plant")
    assert len(trips) >= 1
    stamp, st, f = trips[0]
    assert (f.unit, f.axis) == ("plant", None)
    v = dict(f.values)
    # the plant had published sensors k and waited for /scara/pwm k: the servo had sent pwm k - 1
    assert stamp == f.tick and v["waiting_for_tick"] == str(f.tick)
    # (a publish goes to its readers one after the other, and the servo can be frozen in between:
    # the recorder may miss pwm k - 1; and the launcher's stop resumes the servo (SIGCONT before
    # SIGINT), which may publish a few more PWMs the tripped plant then applies with the bridges off)
    assert ticks[c.TOPIC_PWM] == list(range(len(ticks[c.TOPIC_PWM]))) and ticks[c.TOPIC_PWM][-1] >= f.tick - 2
    assert f.tick in ticks[c.TOPIC_SENSORS]
    # the default timeout; never early, and before the launcher's stall timeout (else nothing is recorded)
    assert v["timeout_s"] == f"{PLANT_S:g}" and PLANT_S <= float(v["pwm_wait_s"]) < STALL_S
    assert dict((x.key, x.value) for x in st.values)["state"] == "tripped"

    summary = json.loads((res.run_dir / "summary.json").read_text())
    kinds = [(x["unit"], x["kind"]) for x in summary["faults"]]
    assert ("plant", "watchdog") in kinds and ("servo", "stalled") in kinds, kinds
    entry = next(x for x in summary["faults"] if x["kind"] == "watchdog")
    assert entry["tick"] == f.tick and entry["values"]["waiting_for_tick"] == str(f.tick)
    assert summary["failure"]["node"] == "servo" and summary["failure"]["kind"] == "stalled"


@pytest.mark.ros
def test_stopped_axis_disables_the_servo_which_runs_on_with_the_pwm_off(runs, long_job, tmp_path):
    stop = 1200
    run = Run(long_job, tmp_path / "run", stop_tick=stop)
    runs.append(run)
    pids = run.pids(300)
    os.kill(pids["axis"], signal.SIGSTOP)
    res = run.join(STALL_S + 60.0)
    assert res.returncode == 1 and res.failed_node == "axis", res.message
    assert not [n for n, pid in pids.items() if _alive(pid)]

    ticks, diags, pwm = _bag(res.bag)
    trips = _watchdog_statuses(diags, "scara_servo")
    assert len(trips) >= 1
    stamp, st, f = trips[0]
    assert f.unit == "servo" and stamp == f.tick
    v = dict(f.values)
    assert v["waiting_for_tick"] == str(f.tick) and v["timeout_s"] == f"{SERVO_S:g}"   # the default
    assert SERVO_S <= float(v["speed_command_wait_s"]) < PLANT_S     # caught before the power stage gives up
    # tick k needed a speed command the axis never sent: k % 5 == 0 or k % 8 == 0, its stamp missing.
    # A publish reaches its readers one by one: frozen in between, the axis may have delivered its last
    # command to the recorder only (the last recorded one is need) or to the servo only (need - 16)
    need = f.tick - f.tick % 8
    assert f.tick % 5 == 0 or f.tick % 8 == 0
    assert ticks[c.TOPIC_SPEED_COMMAND][-1] in (need, need - 8, need - 16)
    assert need - 16 in ticks[c.TOPIC_SPEED_COMMAND]
    # the servo ran on to the end of the run with every bridge off; the plant never tripped
    assert ticks[c.TOPIC_SENSORS][-1] == stop and ticks[c.TOPIC_PWM][-1] >= stop - 1
    off = [m for k, m in pwm if k >= f.tick]
    assert len(off) >= stop - f.tick
    for m in off:
        assert [list(p.positions) for p in m.points] == [[0.0] * 4] and list(m.points[0].effort) == [0.0] * 4
    assert not _watchdog_statuses(diags, "scara_plant")

    summary = json.loads((res.run_dir / "summary.json").read_text())
    kinds = [(x["unit"], x["kind"]) for x in summary["faults"]]
    assert ("servo", "watchdog") in kinds and ("axis", "stalled") in kinds, kinds
    assert ("plant", "watchdog") not in kinds
    assert summary["failure"]["node"] == "axis"


@pytest.mark.ros
def test_a_pwm_after_the_plant_trip_is_applied_with_the_bridges_off_and_the_run_ends(runs, long_job, tmp_path):
    """Servo stopped until the plant's watchdog tripped, then continued: its PWMs arrive late; the plant
    integrates them with every bridge off (the motors brake: I = -K_b w / R) and the run completes."""
    stop, plant_s = 1500, 1.0
    out = tmp_path / "run"
    run = Run(long_job, out, stop_tick=stop, stall_timeout_s=30.0,
              node_params={"plant": {"watchdog_timeout_s": plant_s}, "servo": {"watchdog_timeout_s": 0.0}})
    runs.append(run)
    pids = run.pids(300)
    os.kill(pids["servo"], signal.SIGSTOP)
    deadline = time.monotonic() + 30
    log = out / "logs" / "plant.log"
    while "bridges off" not in log.read_text(errors="replace") and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(pids["servo"], signal.SIGCONT)
    assert "bridges off" in log.read_text(errors="replace")
    res = run.join()
    assert res.returncode == 0 and not res.interrupted, res.message
    ticks, diags, pwm = _bag(res.bag)
    (stamp, _, f), *_ = _watchdog_statuses(diags, "scara_plant")
    assert ticks[c.TOPIC_SENSORS][-1] == stop and ticks[c.TOPIC_PWM] == list(range(stop + 1))
    late = [m for k, m in pwm if k >= f.tick]
    assert any(any(s != 0 for p in m.points for s in p.positions) for m in late)   # the servo still switches
    last_plant = [st for _, st in diags if st.name == "scara_plant"][-1]
    assert dict((x.key, x.value) for x in last_plant.values)["state"] == "tripped"
    # freewheeling, not driven: at the end (>= 100 ms after the trip) each armature current is the
    # dynamic-braking current -K_b w / R within 15 % (it lags w by L / R, 0.4-1.6 ms)
    p = load_robot()
    from scara_record import bag as bagmod

    _, _, omega, tau = bagmod.joint_state_arrays(res.bag, c.TOPIC_MOTOR_STATES)
    assert stop - f.tick >= 500
    for i, m in enumerate(p.motors):
        i_a, brake = tau[-1, i] / m.kt_Nm_per_A, -m.kb_V_s_per_rad * omega[-1, i] / m.resistance_ohm
        assert abs(i_a - brake) <= 0.15 * abs(brake) + 1e-3, (i, i_a, brake)
    summary = json.loads((res.run_dir / "summary.json").read_text())
    assert [(x["unit"], x["kind"]) for x in summary["faults"]] == [("plant", "watchdog")]
