"""Comparison of runs: ``scripts/report RUN --compare OTHER [OTHER ...]``.

:func:`write_compare` loads every run (bag, summary.json, robot file, job), overlays them on the
same axes and tabulates per run and per axis (:data:`AXIS_METRICS`, :data:`RUN_METRICS`) with the
difference of each other run to the first (``RUN``). Output in ``RUN/report/compare/``:
``index.html`` (self-contained, PNGs embedded), ``compare_<plot>.png`` (:data:`PLOTS`),
``compare.json`` and ``compare.csv`` (one row per metric, a column per run, then the differences).

========================= ===================================================================
torque_rms_Nm, _peak_Nm   summary.json ``rms_motor_torque_nm``, ``peak_motor_torque_nm``
current_ripple_A          RMS of the sensed current (/scara/sensors, 0.2 ms) minus its 2 ms
                          centred moving average (:func:`scara_design.traces.current_ripple`)
following_error_counts    summary.json ``max_following_error_pulses``
rms_following_error       RMS of r_k - counts(k) over the run (counts)
final_tcp_error_mm        summary.json ``final_tcp_error_mm``
settling_time_s           entry into the 0.05 mm band for good after the last motion
                          (:func:`scara_design.rundata.settling_time`; plan from the run's job)
========================= ===================================================================
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scara_common.params import AXES
from scara_main.planner import Plan

from scara_design.figures import axes_grid, decimate, finish, own_scale, plt
from scara_design.rundata import (
    RunData,
    load_run,
    motion_end_s,
    moving_axes,
    run_plan,
    settling_time,
    tcp_error_norm_mm,
)
from scara_design.summary import strict_json
from scara_design.traces import Traces, current_ripple, load_traces
from scara_design.verdicts import TCP_SPEC_MM

__all__ = ["AXIS_METRICS", "RUN_METRICS", "PLOTS", "RunSet", "load_compared", "compare_table", "write_compare"]

AXIS_METRICS = ("torque_rms_Nm", "torque_peak_Nm", "current_ripple_A", "following_error_counts",
                "rms_following_error_counts")
RUN_METRICS = ("final_tcp_error_mm", "settling_time_s")
PLOTS = ("torque", "current", "following_error", "tcp_error")
ZOOM_S = 0.02   # width of the current zoom window (s)


@dataclass
class RunSet:
    """One compared run: its label, data, traces, plan (or None) and metrics."""

    label: str
    run_dir: Path
    run: RunData
    traces: Traces
    plan: Plan | None
    metrics: dict[str, Any]


def _label(run_dir: Path, summary: dict[str, Any]) -> str:
    mode = summary.get("pwm_mode")
    return f"{run_dir.name} ({mode})" if mode else run_dir.name


def load_compared(run_dir: str | Path) -> RunSet:
    """Load one run and compute its comparison metrics."""
    run_dir = Path(run_dir)
    run = load_run(run_dir)
    s = run.summary
    plan = run_plan(run_dir, s, run.params)
    tr = load_traces(run_dir / "bag", run.params)
    ripple = current_ripple(tr.t_sens, tr.current_A) if len(tr.t_sens) else np.full(4, math.nan)
    rms_fe = np.sqrt(np.mean(tr.fe_counts.astype(float) ** 2, axis=0)) if len(tr.fe_counts) else np.full(4, math.nan)

    def axis(key: str) -> list[float]:
        d = s.get(key) or {}
        return [float(d[a]) if d.get(a) is not None else math.nan for a in AXES]

    m: dict[str, Any] = {
        "torque_rms_Nm": axis("rms_motor_torque_nm"),
        "torque_peak_Nm": axis("peak_motor_torque_nm"),
        "current_ripple_A": [float(x) for x in ripple],
        "following_error_counts": axis("max_following_error_pulses"),
        "rms_following_error_counts": [float(x) for x in rms_fe],
        "final_tcp_error_mm": float(s["final_tcp_error_mm"]) if s.get("final_tcp_error_mm") is not None else math.nan,
        "settling_time_s": settling_time(run.t_joint, tcp_error_norm_mm(run, plan), motion_end_s(run, plan),
                                         TCP_SPEC_MM),
    }
    return RunSet(_label(run_dir, s), run_dir, run, tr, plan, m)


def _diff(a: float, b: float) -> tuple[float, float]:
    """(b - a, (b - a) / |a| x 100)."""
    d = b - a
    return d, (d / abs(a) * 100.0 if a not in (0.0,) and math.isfinite(a) else math.nan)


def compare_table(sets: Sequence[RunSet]) -> list[dict[str, Any]]:
    """Rows ``{"metric", "axis", "values": [per run], "diff": [(abs, %) per other run vs the first]}``."""
    rows = []
    for key in AXIS_METRICS:
        for i, a in enumerate(AXES):
            vals = [s.metrics[key][i] for s in sets]
            rows.append({"metric": key, "axis": a, "values": vals, "diff": [_diff(vals[0], v) for v in vals[1:]]})
    for key in RUN_METRICS:
        vals = [s.metrics[key] for s in sets]
        rows.append({"metric": key, "axis": "-", "values": vals, "diff": [_diff(vals[0], v) for v in vals[1:]]})
    return rows


# --------------------------------------------------------------------------- plots


def _plots(sets: Sequence[RunSet], out: Path) -> dict[str, Path]:
    pyplot = plt()
    paths = {name: out / f"compare_{name}.png" for name in PLOTS}
    moving = sorted(set().union(*(moving_axes(s.run) for s in sets)))
    colours = [f"C{i}" for i in range(len(sets))]
    _torque(pyplot, sets, colours, paths["torque"])
    _current(pyplot, sets, moving, colours, paths["current"])
    _following_error(pyplot, sets, moving, colours, paths["following_error"])
    _tcp_error(pyplot, sets, colours, paths["tcp_error"])
    pyplot.close("all")
    return paths


def _torque(pyplot, sets: Sequence[RunSet], colours: list[str], path: Path) -> None:
    """K_t I_a per axis of every run on one scale, the first run's rated torque and peak capacity noted."""
    p = sets[0].run.params
    kt = p.motor_array("kt_Nm_per_A")
    fig, axs = axes_grid(pyplot, 4, "Motor torque $K_t I_a$ per axis")
    for i, ax in enumerate(axs):
        ys = []
        for s, c in zip(sets, colours, strict=True):
            t, y = decimate(s.run.t_motor, s.run.motor_torque[:, i])
            ax.plot(t, y, lw=0.8, color=c, alpha=0.8, label=s.label)
            ys.append(y)
        own_scale(ax, ys, [(p.motors[i].rated_torque_Nm, "rated", "tab:orange"),
                           (p.drive.current_limit_A[i] * kt[i], "peak capacity", "tab:red")], "N m")
        ax.set_ylabel(f"{AXES[i]} (N m)")
    finish(fig, axs, path)


def _current(pyplot, sets: Sequence[RunSet], moving: list[int], colours: list[str], path: Path) -> None:
    """Sensed current of every run: the whole run and a zoom on the first run's peak torque."""
    first = sets[0]
    fig, axs = axes_grid(pyplot, len(moving), f"Sensed armature current (0.2 ms A/D); right: {ZOOM_S * 1e3:.0f} ms "
                         "around the first run's peak", cols=2)
    for row, i in enumerate(moving):
        left, right = axs[row, 0], axs[row, 1]
        tau = first.run.motor_torque[:, i]
        t_peak = float(first.run.t_motor[int(np.argmax(np.abs(tau)))]) if len(tau) else 0.0
        for s, c in zip(sets, colours, strict=True):
            t, y = decimate(s.traces.t_sens, s.traces.current_A[:, i])
            left.plot(t, y, lw=0.6, color=c, alpha=0.7, label=s.label)
            sel = np.abs(s.traces.t_sens - t_peak) <= ZOOM_S / 2
            right.step(s.traces.t_sens[sel], s.traces.current_A[sel, i], where="post", lw=0.9, color=c,
                       label=f"{s.label}: ripple {s.metrics['current_ripple_A'][i]:.3g} A")
        left.set_ylabel(f"{AXES[i]} current (A)")
        right.set_ylabel("A")
        left.axvspan(t_peak - ZOOM_S / 2, t_peak + ZOOM_S / 2, color="0.5", alpha=0.15)
    finish(fig, axs, path)


def _following_error(pyplot, sets: Sequence[RunSet], moving: list[int], colours: list[str], path: Path) -> None:
    """r_k - counts(k) of every run, and each other run minus the first at the same ticks."""
    first = sets[0]
    fig, axs = axes_grid(pyplot, len(moving), "Following error $r_k$ - counts(k) (counts); right: run - first run",
                         cols=2)
    for row, i in enumerate(moving):
        left, right = axs[row, 0], axs[row, 1]
        t0, f0 = first.traces.t_fe, first.traces.fe_counts[:, i] if len(first.traces.fe_counts) else np.zeros(0)
        for s, c in zip(sets, colours, strict=True):
            fe = s.traces.fe_counts[:, i] if len(s.traces.fe_counts) else np.zeros(0)
            left.plot(s.traces.t_fe, fe, lw=0.9, color=c, alpha=0.8, label=s.label)
            if s is not first and len(fe) and len(f0):
                d = fe - np.interp(s.traces.t_fe, t0, f0)
                right.plot(s.traces.t_fe, d, lw=0.8, color=c,
                           label=f"{s.label} - first: max |.| {np.max(np.abs(d)):.0f} counts")
        left.set_ylabel(f"{AXES[i]} (counts)")
        right.set_ylabel("difference (counts)")
    finish(fig, axs, path)


def _tcp_error(pyplot, sets: Sequence[RunSet], colours: list[str], path: Path) -> None:
    """|TCP error| of every run over the run, and the settle window with each run's settling time."""
    first = sets[0]
    fig, axs = pyplot.subplots(2, 1, figsize=(9, 6.4), squeeze=False)
    axs = axs[:, 0]
    fig.suptitle("TCP error |P(desired) - P(actual)| (x, y, z); bottom: the settle window")
    t_end = motion_end_s(first.run, first.plan)
    for s, c in zip(sets, colours, strict=True):
        e = tcp_error_norm_mm(s.run, s.plan)
        axs[0].plot(s.run.t_joint, e, lw=0.9, color=c, label=s.label)
        sel = s.run.t_joint >= t_end - 1e-12
        st = s.metrics["settling_time_s"]
        axs[1].plot(s.run.t_joint[sel], e[sel], lw=1, color=c,
                    label=f"{s.label}: settled {st * 1e3:.0f} ms" if math.isfinite(st) else f"{s.label}: not settled")
        if math.isfinite(st):
            axs[1].axvline(t_end + st, color=c, ls="--", lw=0.8)
    axs[0].set_ylabel("mm")
    axs[1].axhspan(0, TCP_SPEC_MM, color="tab:green", alpha=0.15, label=f"{TCP_SPEC_MM} mm band")
    axs[1].set_ylim(0, 4 * TCP_SPEC_MM)
    axs[1].set_ylabel("mm")
    finish(fig, axs, path)


# --------------------------------------------------------------------------- output


def _fmt(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _fmt_diff(d: tuple[float, float]) -> str:
    a, pct = d
    return "-" if not math.isfinite(a) else (f"{a:+.3g} ({pct:+.1f} %)" if math.isfinite(pct) else f"{a:+.3g}")


def table_text(sets: Sequence[RunSet], rows: list[dict[str, Any]]) -> str:
    """The table as plain text (terminal)."""
    head = f"{'metric':28s}{'axis':>5s}" + "".join(f"{s.label[:24]:>26s}" for s in sets) + "".join(
        f"{'diff ' + s.label[:19]:>26s}" for s in sets[1:])
    lines = [head]
    for r in rows:
        lines.append(f"{r['metric']:28s}{r['axis']:>5s}" + "".join(f"{_fmt(v):>26s}" for v in r["values"])
                     + "".join(f"{_fmt_diff(d):>26s}" for d in r["diff"]))
    return "\n".join(lines)


def _html(sets: Sequence[RunSet], rows: list[dict[str, Any]], pngs: dict[str, Path]) -> str:
    esc = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>SCARA run comparison</title>",
             "<style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}td:first-child,th:first-child"
             "{text-align:left}img{max-width:100%;border:1px solid #eee;margin:0.5em 0}</style></head><body>",
             "<h1>SCARA run comparison</h1><p>Runs (the first is the reference of the differences):</p><ol>"]
    for s in sets:
        parts.append(f"<li><b>{esc(s.label)}</b>: job {esc(Path(str(s.run.summary.get('job') or '-')).name)}, "
                     f"robot {esc(Path(str(s.run.summary.get('robot_file') or s.run.params.source)).name)}, "
                     f"engine {esc(str(s.run.summary.get('engine', '-')))}</li>")
    parts.append("</ol><table><tr><th>metric</th><th>axis</th>" + "".join(f"<th>{esc(s.label)}</th>" for s in sets)
                 + "".join(f"<th>{esc(s.label)} - {esc(sets[0].label)}</th>" for s in sets[1:]) + "</tr>")
    for r in rows:
        parts.append(f"<tr><td>{esc(r['metric'])}</td><td>{esc(r['axis'])}</td>"
                     + "".join(f"<td>{esc(_fmt(v))}</td>" for v in r["values"])
                     + "".join(f"<td>{esc(_fmt_diff(d))}</td>" for d in r["diff"]) + "</tr>")
    parts.append("</table>")
    for name, path in pngs.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f"<h2>{esc(name.replace('_', ' '))}</h2>"
                     f"<img alt='{esc(name)}' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_compare(run_dir: str | Path, others: Sequence[str | Path]) -> Path:
    """Compare ``run_dir`` with ``others``; write ``run_dir/report/compare/``; return its index.html."""
    sets = [load_compared(d) for d in (run_dir, *others)]
    labels = [s.label for s in sets]
    for j, s in enumerate(sets):   # equal names (runs/a/x, runs/b/x): number them
        if labels.count(s.label) > 1:
            s.label = f"{j + 1}: {s.label}"
    out = Path(run_dir) / "report" / "compare"
    out.mkdir(parents=True, exist_ok=True)
    rows = compare_table(sets)
    pngs = _plots(sets, out)
    payload = {"runs": [{"label": s.label, "dir": s.run_dir.name} for s in sets],
               "rows": [{**r, "diff": [list(d) for d in r["diff"]]} for r in rows]}
    (out / "compare.json").write_text(json.dumps(strict_json(payload), indent=2) + "\n")
    with (out / "compare.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["metric", "axis", *(s.label for s in sets), *(f"{s.label} - {sets[0].label}" for s in sets[1:])])
        for r in rows:
            w.writerow([r["metric"], r["axis"], *(repr(float(v)) for v in r["values"]),
                        *(repr(float(d[0])) for d in r["diff"])])
    index = out / "index.html"
    index.write_text(_html(sets, rows, pngs))
    return index
