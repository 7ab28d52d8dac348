"""The real-time measurements of ``scripts/bench`` (docs/ros.md, "Real time"; docs/performance.md).

=========================================== ===================================================================
``realtime_rtf_achieved``                   composed drive (servo+plant one process, main and axis separate) in
                                            real time at rtf 1.0 on :data:`JOB` (the Fig. 8 move there and back,
                                            0.5 s dwell at each end, >= 30 s simulated): the time master's clock
                                            (simulated / wall from its first real-time tick to its last)
``realtime_miss_ratio``                     missed / due over every command link of that run
``realtime_worst_lateness_us``              the latest arrival of a missed sample (us after the tick needing it)
``realtime_tcp_after_moves_mm``             the largest TCP error at the end of each dwell (after each move, mm)
``realtime_min_delay_ticks_separate``       separate processes, rtf 1.0, the Fig. 8 job: the smallest PWM link
                                            delay (servo -> plant, ticks; the speed command delayed 8) at which
                                            the misses stay <= 0.1 % (``realtime_separate``: every delay tried)
``realtime_steal_ratio``                    the hypervisor's share of the CPU time during the composed-drive run
                                            (``steal`` of /proc/stat; scara_design.machine_floor.Steal)
``realtime_machine_late_ratio``             the machine's floor: periods in which a bare 0.2 ms loop at the same
                                            priority woke more than one speed-command delay (1.6 ms) late
                                            (scara_design.machine_floor; ``realtime_machine``: its figures)
=========================================== ===================================================================

Every real-time run and the bare loop run at SCHED_FIFO :data:`RT_PRIORITY` where the OS allows it
(``scripts/simulate --rt-priority``; otherwise the normal scheduler, said in ``realtime_machine``).

``--quick`` runs one short motion at rtf 0.1 and only the largest PWM delay (twice at most): it checks that every figure
is measured, not the machine. The runs are children (``python -m scara_bringup.bench_ros graph
--realtime-rtf``), started through the ``child`` callable of scara_design.bench (its JSON result);
this module imports no ROS.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scara_common.params import load_robot
from scara_main import jobs_dir
from scara_main.controller import from_job_file

from scara_design.machine_floor import Steal
from scara_design.rundata import load_run, tcp_error_norm_mm

__all__ = ["KEYS", "JOB", "job_text", "tcp_after_moves", "measure", "MISS_BUDGET_RATIO", "SEPARATE_DELAYS"]

KEYS = ("realtime_rtf_achieved", "realtime_miss_ratio", "realtime_worst_lateness_us", "realtime_tcp_after_moves_mm",
        "realtime_min_delay_ticks_separate", "realtime_steal_ratio", "realtime_machine_late_ratio")
#: the real-time job: the Fig. 8 move (A 0 -> 100 deg) there and back, a dwell at each end
JOB = """job: bench_realtime
robot: null
points:
  home: {joints: [0.0, 0.0, 0.0, 0.0]}
  a100: {joints: [100.0, 0.0, 0.0, 0.0]}
start: home
motions:
{motions}settle: 0.3
"""
MOVE = "  - {{type: ptp, to: {to}, speed: 90, accel: 100, payload: 0.0, dwell: 0.5}}\n"
#: motions of the full run (~1.4 s each: >= 30 s simulated)
MOTIONS = 22
#: the real-time factor of the runs, and of ``--quick`` (a check that every figure is measured, on any machine)
RTF, QUICK_RTF = 1.0, 0.1
#: SCHED_FIFO priority of the real-time runs and of the bare loop (refused: the normal scheduler)
RT_PRIORITY = 10
#: how long the bare loop runs (s; ``--quick``: 1 s)
FLOOR_S, QUICK_FLOOR_S = 20.0, 1.0
#: the miss ratio a delay must keep to count as met
MISS_BUDGET_RATIO = 0.001
#: the speed command's delay in every run (one axis period: the axis answers the encoder of tick k)
CMD_DELAY = 8
#: the PWM delays tried for the separate graph, in order (ticks)
SEPARATE_DELAYS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 80)

Child = Callable[[list[str], Path, float], dict[str, Any]]


def job_text(motions: int, quick: bool = False) -> str:
    """The real-time job; ``quick``: one 10 deg move with a 0.1 s dwell (~0.6 s simulated)."""
    if quick:
        return JOB.replace("a100: {joints: [100.0", "a100: {joints: [10.0").replace(
            "{motions}", MOVE.format(to="a100").replace("dwell: 0.5", "dwell: 0.1"))
    moves = "".join(MOVE.format(to="a100" if i % 2 == 0 else "home") for i in range(motions))
    return JOB.replace("{motions}", moves)


def tcp_after_moves(run_dir: Path, job: Path) -> list[float]:
    """|TCP error| (mm) at the last joint state of each motion's dwell (scara_design.rundata)."""
    params = load_robot()
    _, plan, _ = from_job_file(job, params)
    run = load_run(run_dir, params)
    err = tcp_error_norm_mm(run, plan)
    t = np.asarray(run.t_joint)
    out = []
    for _, _, end in plan.segment_bounds():
        i = int(np.searchsorted(t, end * 2e-4, side="right")) - 1
        if 0 <= i < len(err):
            out.append(float(err[i]))
    return out


def _run(child: Child, job: Path, out: Path, rtf: float, compose: str | None, delays: dict[str, int],
         timeout_s: float) -> dict[str, Any]:
    args = ["graph", "--job", str(job), "--out", str(out), "--realtime-rtf", str(rtf),
            "--rt-priority", str(RT_PRIORITY)]
    if compose:
        args += ["--compose", compose]
    for k, v in delays.items():
        args += ["--link-delay", f"{k}={v}"]
    return child(args, out.with_name(out.name + ".json"), timeout_s)


def measure(child: Child, tmp: Path, quick: bool) -> dict[str, Any]:
    """Every key of :data:`KEYS` (None with a ``<key>_reason`` where a run failed) and the details."""
    res: dict[str, Any] = {}
    job = tmp / "realtime_job.yaml"
    job.write_text(job_text(MOTIONS, quick))
    sim_s = from_job_file(job, None)[2].end_tick * 2e-4
    rtf = QUICK_RTF if quick else RTF
    try:
        steal = Steal().start()
        r = _run(child, job, tmp / "rt_drive", rtf, "servo+plant", {"servo.speed_command": CMD_DELAY},
                 120.0 + 3.0 * sim_s / rtf)
        res["realtime_steal_ratio"] = steal.ratio()
        rt = r.get("realtime") or {}
        if r["returncode"] != 0:
            raise RuntimeError(r["message"])
        tcp = tcp_after_moves(tmp / "rt_drive", job)
        res.update(realtime_rtf_achieved=rt.get("rtf_achieved"), realtime_miss_ratio=rt.get("miss_ratio"),
                   realtime_worst_lateness_us=rt.get("worst_lateness_us"),
                   realtime_tcp_after_moves_mm=max(tcp) if tcp else None)
        res["realtime"] = {"sim_s": sim_s, "delays": {"servo.speed_command": CMD_DELAY}, "tcp_after_moves_mm": tcp,
                           **{k: v for k, v in rt.items() if k != "links"},
                           "links": {n: {k: v for k, v in x.items() if k != "slack_hist"}
                                     for n, x in (rt.get("links") or {}).items()}}
    except Exception as exc:  # noqa: BLE001 - report, keep measuring
        for k in (*KEYS[:4], *(() if res.get("realtime_steal_ratio") is not None else ("realtime_steal_ratio",))):
            res[k], res[f"{k}_reason"] = None, f"{type(exc).__name__}: {exc}"
    res.update(machine_floor(QUICK_FLOOR_S if quick else FLOOR_S))
    res.update(_min_delay_separate(child, tmp, quick))
    return res


def machine_floor(seconds: float) -> dict[str, Any]:
    """``realtime_machine_late_ratio`` and ``realtime_machine`` (scara_design.machine_floor in a child
    process at :data:`RT_PRIORITY`, the slack of the speed command delayed :data:`CMD_DELAY` ticks)."""
    cmd = [sys.executable, "-m", "scara_design.machine_floor", "--seconds", str(seconds),
           "--priority", str(RT_PRIORITY), "--slack-ms", str(CMD_DELAY * 0.2)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=60.0 + 2.0 * seconds, check=True).stdout
        m = json.loads(out)
    except (subprocess.SubprocessError, OSError, ValueError) as exc:
        return {"realtime_machine_late_ratio": None,
                "realtime_machine_late_ratio_reason": f"{type(exc).__name__}: {exc}"}
    return {"realtime_machine_late_ratio": m["late_ratio"], "realtime_machine": m}


def _min_delay_separate(child: Child, tmp: Path, quick: bool) -> dict[str, Any]:
    job = tmp / "realtime_job.yaml" if quick else jobs_dir() / "fig8.yaml"
    tried = []
    # quick: the largest delay, a second time if the machine stalled the first run (a check that the
    # figure is measured, not of the machine)
    for d in SEPARATE_DELAYS[-1:] * 2 if quick else SEPARATE_DELAYS:
        try:
            r = _run(child, job, tmp / f"rt_separate_{d}_{len(tried)}", QUICK_RTF if quick else RTF, None,
                     {"plant.pwm": d, "servo.speed_command": max(CMD_DELAY, d)}, 120.0)
        except Exception as exc:  # noqa: BLE001
            tried.append({"pwm_delay_ticks": d, "error": f"{type(exc).__name__}: {exc}"})
            continue
        rt = r.get("realtime") or {}
        ok = r["returncode"] == 0 and rt.get("miss_ratio") is not None and rt["miss_ratio"] <= MISS_BUDGET_RATIO
        tried.append({"pwm_delay_ticks": d, "ok": ok, "returncode": r["returncode"], "message": r["message"],
                      "miss_ratio": rt.get("miss_ratio"),
                      "rtf_achieved": rt.get("rtf_achieved"), "overruns": rt.get("overruns"),
                      "pwm_slack_us": ((rt.get("links") or {}).get("plant.pwm") or {}).get("slack_us")})
        if ok:
            return {"realtime_min_delay_ticks_separate": d, "realtime_separate": tried}
    return {"realtime_min_delay_ticks_separate": None, "realtime_separate": tried,
            "realtime_min_delay_ticks_separate_reason": "no delay tried kept the misses <= 0.1 % (see "
                                                        "realtime_separate: the master's overruns and the PWM slack)"}
