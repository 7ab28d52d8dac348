"""The report's figures (matplotlib, Agg): one PNG per plot of :data:`PLOTS` (listed in scara_design.report).

Conventions that keep the plots honest at a glance:

- every signal is drawn on its own scale (:func:`own_scale`): a limit line (rated, peak capacity,
  current limit, DCV, maximum speed) is drawn when it lies near the signal and otherwise named in
  an "off scale" note, so a signal of a few hundredths of N m does not sit flat against a 1 N m line;
- the following error is the axis controller's ``r_k - counts(k)`` in encoder counts, the same
  definition as summary.json's ``max_following_error_pulses`` (one source:
  :func:`scara_design.summary.following_error_series`);
- the TCP error gets a panel zoomed on the settle window with the 0.05 mm band;
- titles name a paper figure only when the run is that paper case (``case``: "fig7", "fig8").
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scara_common.params import AXES, RobotParams

from scara_design.rundata import (
    RunData,
    desired_at,
    motion_end_s,
    moving_axes,
    settling_time,
    tcp_error_mm,
    tcp_error_norm_mm,
)
from scara_design.traces import Traces
from scara_design.verdicts import TCP_SPEC_MM

__all__ = ["PLOTS", "MAX_PLOT_POINTS", "plt", "unit", "decimate", "own_scale", "mark_faults", "axes_grid", "finish",
           "plot_run", "deadline_slack"]

#: the report's plots, one PNG each (described in scara_design.report)
PLOTS = (
    "motor_torque",
    "joint_position",
    "joint_velocity",
    "position_difference",
    "velocity_difference",
    "tcp_error",
    "motor_current",
    "supply_voltage",
    "speed_command",
)

MAX_PLOT_POINTS = 4000  # per line; the 5 kHz topics are decimated to this
NEAR = 1.5              # a limit line within NEAR x the signal's extent is drawn, else noted


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def unit(params: RobotParams, i: int, kind: str) -> tuple[float, str]:
    """(scale, unit) for display of axis i: rad -> deg, m -> mm."""
    pris = params.joints[i].prismatic
    if kind == "pos":
        return (1e3, "mm") if pris else (180.0 / math.pi, "deg")
    return (1e3, "mm/s") if pris else (180.0 / math.pi, "deg/s")


def decimate(*arrays: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> list[np.ndarray]:
    n = len(arrays[0])
    step = max(1, math.ceil(n / max_points))
    return [a[::step] for a in arrays]


def own_scale(ax, signals: list[np.ndarray], limits: list[tuple[float, str, str]], unit_text: str) -> None:
    """Scale ``ax`` to ``signals``; draw each +-limit ``(value, label, colour)`` near them, note the rest.

    A limit counts as near when it is within :data:`NEAR` x the largest |signal|; the y range then
    grows to show it. The others are listed in an "off scale" note with the signal's peak as a %
    of them.
    """
    arrays = [np.asarray(s, float).ravel() for s in signals if len(s)]
    vals = np.concatenate(arrays) if arrays else np.zeros(0)
    vals = vals[np.isfinite(vals)]
    peak = float(np.max(np.abs(vals))) if len(vals) else 0.0
    lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (-1.0, 1.0)
    notes = []
    for value, label, colour in limits:
        if peak > 0 and value <= NEAR * peak:
            for sgn in (1, -1):
                ax.axhline(sgn * value, color=colour, ls="-." if "peak" in label or "limit" in label else "--",
                           lw=0.9, label=f"+-{label}" if sgn > 0 else None)
            lo, hi = min(lo, -value), max(hi, value)
        else:
            share = f", peak {100 * peak / value:.1f} % of it" if value > 0 else ""
            notes.append(f"{label} +-{value:.4g} {unit_text}{share}")
    span = hi - lo if hi > lo else max(abs(hi), 1e-9)
    ax.set_ylim(lo - 0.08 * span, hi + 0.08 * span)
    if notes:
        ax.text(0.01, 0.04, "off scale: " + "; ".join(notes), transform=ax.transAxes, fontsize=7,
                color="0.25", bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"})


def mark_faults(ax, faults: list[dict[str, Any]]) -> None:
    for j, f in enumerate(faults):
        t = f.get("time_s")
        if t is None:
            continue
        label = f"fault: {f.get('kind', '?')} ({f.get('unit', '?')}, axis {f.get('axis', '-')})"
        ax.axvline(float(t), color="red", ls=":", lw=1.2, label=label if j < 3 else None)


def axes_grid(pyplot, n: int, title: str, cols: int = 1):
    fig, axs = pyplot.subplots(n, cols, figsize=(9 if cols == 1 else 11, 2.3 * n + 0.8), sharex="col",
                               squeeze=False)
    fig.suptitle(title)
    return fig, (axs[:, 0] if cols == 1 else axs)


def finish(fig, axs, path: Path, xlabel: str = "time (s)", rect: tuple[float, ...] = (0, 0, 1, 1)) -> None:
    axs = np.asarray(axs)
    for ax in axs[-1].ravel() if axs.ndim == 2 else axs[-1:]:
        ax.set_xlabel(xlabel)
    for ax in axs.ravel():
        ax.grid(True, alpha=0.3)
        if ax.get_legend() is None and ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout(rect=rect)
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    fig.savefig(path, dpi=90, metadata={"Title": title})   # the title as PNG text, for readers and tests
    fig.clf()


def _title(base: str, case: str | None, fig: dict[str, str]) -> str:
    return f"{base} ({fig[case]})" if case in fig else base


def plot_run(run: RunData, traces: Traces, out: Path, case: str | None = None, plan: Any = None
             ) -> dict[str, Path]:
    """Write every plot of the run to ``out/<name>.png``; return {name: path}. ``plan``: the run's
    :class:`scara_main.planner.Plan` if known (exact motion end for the settle window)."""
    pyplot = plt()
    paths = {name: out / f"{name}.png" for name in PLOTS}
    moving = moving_axes(run)
    q_des, qd_des = desired_at(run, run.t_joint)
    _motor_torque(pyplot, run, case, paths["motor_torque"])
    _joint_tracking(pyplot, run, moving, run.q, q_des, "pos", case, paths["joint_position"])
    _joint_tracking(pyplot, run, moving, run.qd, qd_des, "vel", case, paths["joint_velocity"])
    _following_error(pyplot, run, traces, moving, case, paths["position_difference"])
    _velocity_difference(pyplot, run, moving, qd_des, case, paths["velocity_difference"])
    _tcp_error(pyplot, run, tcp_error_mm(run), plan, case, paths["tcp_error"])
    _motor_current(pyplot, run, paths["motor_current"])
    _supply_voltage(pyplot, run, paths["supply_voltage"])
    _speed_command(pyplot, run, paths["speed_command"])
    rt = run.summary.get("realtime")
    if isinstance(rt, dict) and rt.get("links"):
        paths["deadline_slack"] = out / "deadline_slack.png"
        deadline_slack(pyplot, rt, paths["deadline_slack"])
    pyplot.close("all")
    return paths


def deadline_slack(pyplot, rt: dict[str, Any], path: Path) -> None:
    """Real-time runs: per command link the histogram of slack (the tick's execution minus the sample's
    arrival, us; summary.json ``realtime.links.<link>.slack_hist``) and the misses beside it."""
    links = rt["links"]
    fig, axs = axes_grid(pyplot, len(links), f"Deadline slack per link (real time at rtf {rt.get('rtf_requested')}, "
                         f"kept {rt.get('rtf_achieved')}; misses {rt.get('misses')} / {rt.get('due')})")
    for ax, (name, link) in zip(axs, sorted(links.items()), strict=True):
        edges = link["slack_hist"]["edges_us"]
        counts = link["slack_hist"]["counts"]
        labels = [f"<{edges[0]}"] + [f"{a}-{b}" for a, b in zip(edges, edges[1:], strict=False)] + [f">={edges[-1]}"]
        x = np.arange(len(counts))
        ax.bar(x, counts, color="tab:blue", label="in time (slack bin, us)")
        ax.bar([len(counts)], [link["misses"]], color="tab:red", label="missed (held the last value)")
        ax.set_xticks(list(x) + [len(counts)], labels + ["missed"], fontsize=7, rotation=30)
        ax.set_ylabel("samples")
        ax.set_title(f"{name}: due {link['due']}, missed {link['misses']}, worst lateness "
                     f"{link['worst_lateness_us']:.0f} us, slack p1 {link['slack_us']['p1']} us", fontsize=9)
    finish(fig, axs, path, xlabel="slack (us)")


def _motor_torque(pyplot, run: RunData, case: str | None, path: Path) -> None:
    """K_t I_a per axis on its own scale, rated torque and peak capacity (current limit x K_t) noted."""
    p = run.params
    kt = p.motor_array("kt_Nm_per_A")
    rated = p.motor_array("rated_torque_Nm")
    cap = np.asarray(p.drive.current_limit_A) * kt
    fig7 = {"fig7": "paper Fig. 7: every joint full range, 4 kg, full speed"}
    fig, axs = axes_grid(pyplot, 4, _title("Motor torque $K_t I_a$ per axis", case, fig7))
    tm, tau = decimate(run.t_motor, run.motor_torque)
    for i, ax in enumerate(axs):
        ax.plot(tm, tau[:, i], lw=1, label=f"{AXES[i]} motor torque")
        own_scale(ax, [tau[:, i]], [(rated[i], "rated", "tab:orange"),
                                    (cap[i], "peak capacity (current limit x $K_t$)", "tab:red")], "N m")
        ax.set_ylabel(f"{AXES[i]} torque (N m)")
        mark_faults(ax, run.faults)
    finish(fig, axs, path)


def _joint_tracking(pyplot, run: RunData, moving: list[int], act: np.ndarray, des: np.ndarray, kind: str,
                    case: str | None, path: Path) -> None:
    """Desired (16 ms samples and interpolated ``des``) and actual ``act`` joint position (``kind``
    "pos") or velocity ("vel") of each moving axis (Fig. 8)."""
    title = "Desired and actual joint position" if kind == "pos" else "Desired and actual joint velocity"
    fig, axs = axes_grid(pyplot, len(moving), _title(title, case, {"fig8": "Fig. 8"}))
    for ax, i in zip(axs, moving, strict=True):
        s, u = unit(run.params, i, kind)
        ax.plot(run.t_des, (run.q_des if kind == "pos" else run.qd_des)[:, i] * s, "o", ms=2.5,
                color="tab:gray", label="desired (16 ms samples)")
        ax.plot(run.t_joint, des[:, i] * s, lw=1, ls="--", label="desired (interpolated)")
        ax.plot(run.t_joint, act[:, i] * s, lw=1, label="actual")
        ax.set_ylabel(f"{AXES[i]} ({u})")
        mark_faults(ax, run.faults)
    finish(fig, axs, path)


def _velocity_difference(pyplot, run: RunData, moving: list[int], qd_des: np.ndarray, case: str | None,
                         path: Path) -> None:
    """Desired - actual joint velocity at the 1 ms joint-state stamps (Fig. 10)."""
    fig, axs = axes_grid(pyplot, len(moving), _title("Velocity difference desired - actual", case,
                                                    {"fig8": "Fig. 10"}))
    for ax, i in zip(axs, moving, strict=True):
        s, u = unit(run.params, i, "vel")
        ax.plot(run.t_joint, (qd_des - run.qd)[:, i] * s, lw=1,
                label=f"{AXES[i]} desired - actual (1 ms joint states)")
        ax.set_ylabel(f"{AXES[i]} ({u})")
        mark_faults(ax, run.faults)
    finish(fig, axs, path)


def _motor_current(pyplot, run: RunData, path: Path) -> None:
    """Armature current K_t I_a / K_t per axis on its own scale, the drive's current limit noted."""
    p = run.params
    kt = p.motor_array("kt_Nm_per_A")
    fig, axs = axes_grid(pyplot, 4, "Armature current $I_a$ per axis (1 ms motor states)")
    tm, tau = decimate(run.t_motor, run.motor_torque)
    for i, ax in enumerate(axs):
        ax.plot(tm, tau[:, i] / kt[i], lw=1, label=f"{AXES[i]} current")
        own_scale(ax, [tau[:, i] / kt[i]], [(p.drive.current_limit_A[i], "current limit", "tab:red")], "A")
        ax.set_ylabel(f"{AXES[i]} current (A)")
        mark_faults(ax, run.faults)
    finish(fig, axs, path)


def _supply_voltage(pyplot, run: RunData, path: Path) -> None:
    """Mean applied voltage of each 0.2 ms PWM schedule and the commanded duty x DCV."""
    fig, axs = axes_grid(pyplot, 4, "Mean supplied voltage per 0.2 ms period (PWM schedule) and duty")
    tp, vm, du = decimate(run.t_pwm, run.v_mean, run.duty)
    bus = run.params.drive.bus_voltage_V
    for i, ax in enumerate(axs):
        if len(tp):
            ax.plot(tp, vm[:, i], lw=0.8, label=f"{AXES[i]} mean voltage (V)")
            ax.plot(tp, du[:, i] * bus, lw=0.8, ls="--", label="commanded duty x DCV (V)")
        own_scale(ax, [vm[:, i], du[:, i] * bus] if len(tp) else [], [(bus, "DCV", "tab:red")], "V")
        ax.set_ylabel(f"{AXES[i]} voltage (V)")
        mark_faults(ax, run.faults)
    finish(fig, axs, path)


def _following_error(pyplot, run: RunData, traces: Traces, moving: list[int], case: str | None, path: Path) -> None:
    """r_k - counts(k) in counts (left) and the joint angle it amounts to (right)."""
    p = run.params
    fig, axs = axes_grid(pyplot, len(moving), _title("Following error $r_k$ - counts(k), encoder counts", case,
                                                    {"fig8": "Fig. 9"}))
    cpr, n = p.motor_array("counts_per_rev"), p.motor_array("gear_ratio")
    for ax, i in zip(axs, moving, strict=True):
        fe = traces.fe_counts[:, i] if len(traces.fe_counts) else np.zeros(0)
        ax.plot(traces.t_fe, fe, lw=1, label=f"{AXES[i]}: $r_k$ - counts(k) at the 1.6 ms axis samples")
        if len(fe):
            k = int(np.argmax(np.abs(fe)))
            ax.plot(traces.t_fe[k], fe[k], "v", color="tab:red", label=f"max |.| = {abs(int(fe[k]))} counts "
                    "= summary max_following_error_pulses")
        limit = p.protection.following_error_limit_counts[i] if p.protection else None
        if limit is not None:
            own_scale(ax, [fe], [(float(limit), "protection limit", "tab:red")], "counts")
        s, u = unit(p, i, "pos")
        per_count = 2 * math.pi / (cpr[i] * n[i]) * s                # joint display unit per count
        sec = ax.secondary_yaxis("right", functions=(lambda c, k=per_count: c * k, lambda d, k=per_count: d / k))
        sec.set_ylabel(f"joint {u}", fontsize=8)
        ax.set_ylabel(f"{AXES[i]} (counts)")
        mark_faults(ax, run.faults)
    fig.text(0.5, 0.005, "$r_k$: the axis controller's setpoint, interpolated over the 10 axis samples of each 16 ms "
             "period; it leads the plan by one 1.6 ms step, so it is larger than plan - actual at the same instant",
             ha="center", va="bottom", fontsize=7, color="0.3")
    finish(fig, axs, path, rect=(0, 0.03, 1, 1))


def _tcp_error(pyplot, run: RunData, err: np.ndarray, plan: Any, case: str | None, path: Path) -> None:
    """X and Y error over the run, then a panel zoomed on the settle window with the +-0.05 mm band."""
    tj = run.t_joint
    band = TCP_SPEC_MM
    norm = tcp_error_norm_mm(run, plan)
    t_end = motion_end_s(run, plan)
    fig, axs = pyplot.subplots(3, 1, figsize=(9, 8.2), squeeze=False)
    axs = axs[:, 0]
    fig.suptitle(_title("End-effector position error FK(desired) - FK(actual)", case, {"fig8": "Fig. 11"}))
    for k, (ax, lbl) in enumerate(zip(axs[:2], ("X", "Y"), strict=True)):
        ax.plot(tj, err[:, k], lw=1, label=f"{lbl} error")
        ax.axvspan(t_end, tj[-1] if len(tj) else t_end, color="tab:green", alpha=0.08, label="settle window")
        ax.set_ylabel(f"{lbl} error (mm)")
        if k:
            ax.sharex(axs[0])
        mark_faults(ax, run.faults)
    ax = axs[2]
    sel = tj >= t_end - 1e-12
    ts = tj[sel]
    if len(ts):
        ax.axhspan(-band, band, color="tab:green", alpha=0.15, label=f"+-{band} mm specification")
        ax.plot(ts, err[sel, 0], lw=1, label="X error")
        ax.plot(ts, err[sel, 1], lw=1, label="Y error")
        ax.plot(ts, norm[sel], lw=1.2, color="k", label="|error| (x, y, z)")
        final = float(norm[-1])
        ok = final <= band
        ax.plot(ts[-1], final, "s", color="tab:green" if ok else "tab:red",
                label=f"final |error| {final:.4f} mm: {'within' if ok else 'OUTSIDE'} {band} mm")
        st = settling_time(tj, norm, t_end, band)
        if math.isfinite(st):
            ax.axvline(t_end + st, color="tab:green", ls="--", lw=1,
                       label=f"inside for good after {st * 1e3:.0f} ms")
        lim = max(4 * band, 1.3 * final)
        ax.set_ylim(-lim, lim)
        peak = float(np.max(norm[sel]))
        if peak > lim:
            ax.text(0.99, 0.04, f"clipped: |error| up to {peak:.3g} mm at the motion end", transform=ax.transAxes,
                    ha="right", fontsize=7, bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.8"})
        if len(ts) > 1:
            ax.set_xlim(ts[0], ts[-1])
        mark_faults(ax, run.faults)
        ax.legend(loc="upper center", fontsize=7, ncol=3)
    ax.set_title(f"settle window: from the end of the motion ({t_end:.3f} s) to the end of the run", fontsize=9)
    ax.set_ylabel("error (mm)")
    finish(fig, axs, path)


def _speed_command(pyplot, run: RunData, path: Path) -> None:
    """Left: command and motor speed on one scale; right: their difference (command held at the motor stamps)."""
    p = run.params
    vmax = p.drive.speed_command_vmax_V
    wmax = p.motor_array("max_speed_rad_s")
    fig, axs = axes_grid(pyplot, 4, "Speed command (D/A volts x $w_{max}$ / $V_{max}$) and motor speed; "
                         "right: command - motor speed", cols=2)
    tm, wm = decimate(run.t_motor, run.motor_speed)
    for i in range(4):
        left, right = axs[i, 0], axs[i, 1]
        cmd = run.cmd_volts[:, i] / vmax * wmax[i] if len(run.t_cmd) else np.zeros(0)
        if len(run.t_cmd):
            left.step(run.t_cmd, cmd, where="post", lw=1.6, color="tab:orange", alpha=0.7, label="speed command")
        left.plot(tm, wm[:, i], lw=0.8, color="tab:blue", label="motor speed (1 ms)")
        own_scale(left, [cmd, wm[:, i]], [(wmax[i], "max speed (D/A full scale)", "tab:red")], "rad/s")
        left.set_ylabel(f"{AXES[i]} (rad/s motor)")
        if len(run.t_cmd) and len(tm):   # no motor states (an external drive): no difference to plot
            j = np.clip(np.searchsorted(run.t_cmd, tm, side="right") - 1, 0, len(cmd) - 1)
            diff = cmd[j] - wm[:, i]
            right.plot(tm, diff, lw=0.8, color="tab:purple",
                       label=f"command - speed, RMS {np.sqrt(np.mean(diff**2)):.3g}")
            own_scale(right, [diff], [], "rad/s")
        right.set_ylabel("difference (rad/s)")
        mark_faults(left, run.faults)
        mark_faults(right, run.faults)
    finish(fig, axs, path)
