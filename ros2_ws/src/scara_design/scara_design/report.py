"""Report of one run (Section V, Figs. 7-11): PNG plots and one self-contained HTML page.

``scripts/report RUN_DIR`` -> :func:`write_report` reads ``RUN_DIR/bag`` and ``RUN_DIR/summary.json``
and writes ``RUN_DIR/report/*.png`` and ``RUN_DIR/report/index.html`` (the PNGs embedded as
base64 data URIs, so the page opens with no network and can be mailed on its own).

Plots (one PNG each, file names in :data:`PLOTS`):

=================== ======================================================================
motor_torque        K_t I_a per axis with +-rated and +-peak (current_limit * K_t) torque (Fig. 7)
joint_position      desired and actual joint position of each moving axis (Fig. 8)
joint_velocity      desired and actual joint velocity of each moving axis (Fig. 8)
position_difference desired - actual joint position, desired interpolated to the actual stamps (Fig. 9)
velocity_difference desired - actual joint velocity (Fig. 10)
tcp_error           end-effector X and Y error FK(desired) - FK(actual) over time and final (Fig. 11)
motor_current       armature current K_t I_a / K_t with the drive's current limit
supply_voltage      mean voltage applied over each 0.2 ms period (from the PWM schedule) and duty
speed_command       speed command (D/A volts scaled to motor rad/s) and measured motor speed
=================== ======================================================================

Faults of ``summary.json`` (``faults``: list of {time_s, unit, axis, kind, ...}) are marked on
every time axis. The desired state arrives every 16 ms; it is interpolated to the 1 ms actual
stamps with cubic Hermite interpolation of (q_des, qd_des) for position, linearly for velocity.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scara_common.params import AXES, RobotParams, load_robot

__all__ = ["PLOTS", "RunData", "load_run", "hermite", "desired_at", "tcp_error_mm", "write_report", "main"]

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


@dataclass
class RunData:
    """Time series of one run (time in s, per-axis arrays of shape (N, 4), SI units)."""

    params: RobotParams
    t_joint: np.ndarray            # /scara/joint_states stamps
    q: np.ndarray                  # rad / m
    qd: np.ndarray                 # rad/s / m/s
    t_motor: np.ndarray            # /scara/motor_states stamps
    motor_speed: np.ndarray        # rad/s
    motor_torque: np.ndarray       # K_t I_a, N m
    t_des: np.ndarray              # /scara/desired_joint_states stamps
    q_des: np.ndarray
    qd_des: np.ndarray
    t_cmd: np.ndarray = field(default_factory=lambda: np.zeros(0))   # /scara/speed_command stamps
    cmd_volts: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    t_pwm: np.ndarray = field(default_factory=lambda: np.zeros(0))   # /scara/pwm stamps
    duty: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))     # commanded duty
    v_mean: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))   # mean applied voltage, V
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def faults(self) -> list[dict[str, Any]]:
        f = self.summary.get("faults", [])
        return list(f) if isinstance(f, list) else []


# --------------------------------------------------------------------------- analysis


def hermite(t: np.ndarray, tk: np.ndarray, yk: np.ndarray, dyk: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of samples (tk, yk, dyk) at times t (held outside [tk0, tkN]).

    ``yk``, ``dyk`` have shape (M,) or (M, n); returns shape (len(t),) or (len(t), n).
    """
    t = np.asarray(t, float)
    tk = np.asarray(tk, float)
    yk, dyk = np.asarray(yk, float), np.asarray(dyk, float)
    if len(tk) == 1:
        return np.repeat(yk[:1], len(t), axis=0)
    tc = np.clip(t, tk[0], tk[-1])
    j = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, len(tk) - 2)
    h = tk[j + 1] - tk[j]
    s = (tc - tk[j]) / h
    if yk.ndim == 2:
        s, h = s[:, None], h[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * yk[j] + h10 * h * dyk[j] + h01 * yk[j + 1] + h11 * h * dyk[j + 1]


def desired_at(run: RunData, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Desired (q, qd) interpolated to times ``t`` (s): Hermite for q, linear for qd."""
    q = hermite(t, run.t_des, run.q_des, run.qd_des)
    qd = np.stack([np.interp(t, run.t_des, run.qd_des[:, i]) for i in range(4)], axis=1)
    return q, qd


def fk_xy(params: RobotParams, q: np.ndarray) -> np.ndarray:
    """Tool (x, y) in m of joint samples q (N, 4), Eq. (1)."""
    t1, t12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack([params.a1_m * np.cos(t1) + params.a2_m * np.cos(t12),
                     params.a1_m * np.sin(t1) + params.a2_m * np.sin(t12)], axis=1)


def tcp_error_mm(run: RunData) -> np.ndarray:
    """End-effector error FK(desired) - FK(actual) in mm, (N, 2) at the joint-state stamps."""
    q_des, _ = desired_at(run, run.t_joint)
    return (fk_xy(run.params, q_des) - fk_xy(run.params, run.q)) * 1e3


def moving_axes(run: RunData, tol: float = 1e-9) -> list[int]:
    """Axes whose desired position changes during the run (all four if none does)."""
    span = np.ptp(run.q_des, axis=0) if len(run.q_des) else np.zeros(4)
    axes = [i for i in range(4) if span[i] > tol]
    return axes or [0, 1, 2, 3]


def mean_voltage(params: RobotParams, starts_ns: Sequence[int], states: Sequence[Sequence[int]],
                 period_ns: int) -> np.ndarray:
    """Mean applied voltage (V, (4,)) of one PWM schedule: DCV * sum(state_j * width_j) / period.

    The sum is an exact integer (ns), so the result does not depend on the summation order.
    """
    ends = (*starts_ns[1:], period_ns)
    on_ns = [sum(int(st[i]) * (e - s) for s, e, st in zip(starts_ns, ends, states, strict=True))
             for i in range(4)]
    return params.drive.bus_voltage_V * np.array(on_ns, float) / period_ns


def _decimate(*arrays: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> list[np.ndarray]:
    n = len(arrays[0])
    step = max(1, math.ceil(n / max_points))
    return [a[::step] for a in arrays]


# --------------------------------------------------------------------------- loading


def _params_for(run_dir: Path, summary: dict[str, Any]) -> RobotParams:
    for cand in (run_dir / "robot.yaml", summary.get("robot_file"), summary.get("params_file")):
        if cand and Path(cand).is_file():
            return load_robot(cand)
    return load_robot()


def load_run(run_dir: str | Path, params: RobotParams | None = None) -> RunData:
    """Read ``run_dir/bag`` and ``run_dir/summary.json`` (optional) into a :class:`RunData`."""
    from scara_common import msgfields as wire
    from scara_common.records import (
        TOPIC_DESIRED,
        TOPIC_JOINT_STATES,
        TOPIC_MOTOR_STATES,
        TOPIC_PWM,
        TOPIC_SPEED_COMMAND,
    )
    from scara_common.timebase import TICK_NS
    from scara_record import bag as bagmod
    from scara_record import cdr as messages
    from scara_ros.rclpy_msgs import pwm_from_cdr_fast

    run_dir = Path(run_dir)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    params = params or _params_for(run_dir, summary)
    bag_dir = run_dir / "bag"
    t_cmd, volts, t_pwm, duty, vm = [], [], [], [], []

    def other(topic: str, _log_ns: int, msg: Any) -> None:
        if topic == TOPIC_SPEED_COMMAND:
            sc = wire.decode_speed_command(msg)
            t_cmd.append(sc.tick * TICK_NS * 1e-9)
            volts.append(sc.volts)
        else:   # raw CDR: the nodes' fast parser, the generic decoder for any other layout
            s = pwm_from_cdr_fast(msg)
            if s is None:
                s = wire.decode_pwm(messages.typestore().deserialize_cdr(msg, wire.TOPIC_TYPES[TOPIC_PWM]))
            t_pwm.append(s.tick * TICK_NS * 1e-9)
            duty.append(s.duty)
            vm.append(mean_voltage(params, s.starts_ns, s.states, TICK_NS))

    js = bagmod.multi_joint_state_arrays(bag_dir, [TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_DESIRED],
                                         [TOPIC_SPEED_COMMAND, TOPIC_PWM], other, raw_others=[TOPIC_PWM])
    tj, qj, qdj, _ = js[TOPIC_JOINT_STATES]
    tm, _, wm, taum = js[TOPIC_MOTOR_STATES]
    tdes, qdes, qddes, _ = js[TOPIC_DESIRED]
    return RunData(
        params=params,
        t_joint=tj, q=qj, qd=qdj, t_motor=tm, motor_speed=wm, motor_torque=taum,
        t_des=tdes, q_des=qdes, qd_des=qddes,
        t_cmd=np.asarray(t_cmd), cmd_volts=np.asarray(volts, float).reshape(-1, 4),
        t_pwm=np.asarray(t_pwm), duty=np.asarray(duty, float).reshape(-1, 4),
        v_mean=np.asarray(vm, float).reshape(-1, 4),
        summary=summary,
    )


# --------------------------------------------------------------------------- plotting


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _unit(params: RobotParams, i: int, kind: str) -> tuple[float, str]:
    """(scale, unit) for display of axis i: rad -> deg, m -> mm."""
    pris = params.joints[i].prismatic
    if kind == "pos":
        return (1e3, "mm") if pris else (180.0 / math.pi, "deg")
    return (1e3, "mm/s") if pris else (180.0 / math.pi, "deg/s")


def _mark_faults(ax, faults: list[dict[str, Any]]) -> None:
    for j, f in enumerate(faults):
        t = f.get("time_s")
        if t is None:
            continue
        label = f"fault: {f.get('kind', '?')} ({f.get('unit', '?')}, axis {f.get('axis', '-')})"
        ax.axvline(float(t), color="red", ls=":", lw=1.2, label=label if j < 3 else None)


def _axes_grid(plt, n: int, title: str):
    fig, axs = plt.subplots(n, 1, figsize=(9, 2.3 * n + 0.8), sharex=True, squeeze=False)
    fig.suptitle(title)
    return fig, axs[:, 0]


def _finish(fig, axs, path: Path, xlabel: str = "time (s)") -> None:
    axs[-1].set_xlabel(xlabel)
    for ax in axs:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    fig.clf()


def _plot_all(run: RunData, out: Path) -> dict[str, Path]:
    plt = _plt()
    p = run.params
    faults = run.faults
    paths = {name: out / f"{name}.png" for name in PLOTS}
    moving = moving_axes(run)
    kt = p.motor_array("kt_Nm_per_A")
    rated = p.motor_array("rated_torque_Nm")
    peak = np.asarray(p.drive.current_limit_A) * kt

    # Fig. 7: motor torque with rated and peak torque
    fig, axs = _axes_grid(plt, 4, "Motor torque $K_t I_a$ per axis (Fig. 7)")
    tm, tau = _decimate(run.t_motor, run.motor_torque)
    for i, ax in enumerate(axs):
        ax.plot(tm, tau[:, i], lw=1, label=f"{AXES[i]} motor torque")
        for sgn in (1, -1):
            ax.axhline(sgn * rated[i], color="tab:orange", ls="--", lw=0.9, label="rated" if sgn > 0 else None)
            ax.axhline(sgn * peak[i], color="tab:red", ls="-.", lw=0.9,
                       label="peak = current limit x $K_t$" if sgn > 0 else None)
        ax.set_ylabel(f"{AXES[i]} torque (N m)")
        _mark_faults(ax, faults)
    _finish(fig, axs, paths["motor_torque"])

    q_des, qd_des = desired_at(run, run.t_joint)
    tj = run.t_joint
    for name, kind, act, des, title in (
        ("joint_position", "pos", run.q, q_des, "Desired and actual joint position (Fig. 8)"),
        ("joint_velocity", "vel", run.qd, qd_des, "Desired and actual joint velocity (Fig. 8)"),
    ):
        fig, axs = _axes_grid(plt, len(moving), title)
        for ax, i in zip(axs, moving, strict=True):
            s, u = _unit(p, i, kind)
            ax.plot(run.t_des, (run.q_des if kind == "pos" else run.qd_des)[:, i] * s, "o", ms=2.5,
                    color="tab:gray", label="desired (16 ms samples)")
            ax.plot(tj, des[:, i] * s, lw=1, ls="--", label="desired (interpolated)")
            ax.plot(tj, act[:, i] * s, lw=1, label="actual")
            ax.set_ylabel(f"{AXES[i]} ({u})")
            _mark_faults(ax, faults)
        _finish(fig, axs, paths[name])

    for name, kind, diff, title in (
        ("position_difference", "pos", q_des - run.q, "Position difference desired - actual (Fig. 9)"),
        ("velocity_difference", "vel", qd_des - run.qd, "Velocity difference desired - actual (Fig. 10)"),
    ):
        fig, axs = _axes_grid(plt, len(moving), title)
        for ax, i in zip(axs, moving, strict=True):
            s, u = _unit(p, i, kind)
            ax.plot(tj, diff[:, i] * s, lw=1, label=f"{AXES[i]} desired - actual")
            ax.set_ylabel(f"{AXES[i]} ({u})")
            _mark_faults(ax, faults)
        _finish(fig, axs, paths[name])

    # Fig. 11: end-effector error
    err = tcp_error_mm(run)
    fig, axs = _axes_grid(plt, 2, "End-effector position error FK(desired) - FK(actual) (Fig. 11)")
    for k, (ax, lbl) in enumerate(zip(axs, ("X", "Y"), strict=True)):
        ax.plot(tj, err[:, k], lw=1, label=f"{lbl} error")
        if len(err):
            ax.plot(tj[-1], err[-1, k], "s", color="tab:red", label=f"final: {err[-1, k]:+.4f} mm")
        ax.axhline(0.05, color="tab:green", ls="--", lw=0.8, label="+-0.05 mm")
        ax.axhline(-0.05, color="tab:green", ls="--", lw=0.8)
        ax.set_ylabel(f"{lbl} error (mm)")
        _mark_faults(ax, faults)
    _finish(fig, axs, paths["tcp_error"])

    # motor current with the drive's current limit
    fig, axs = _axes_grid(plt, 4, "Armature current $I_a$ per axis")
    for i, ax in enumerate(axs):
        ax.plot(tm, tau[:, i] / kt[i], lw=1, label=f"{AXES[i]} current")
        lim = p.drive.current_limit_A[i]
        ax.axhline(lim, color="tab:red", ls="-.", lw=0.9, label="current limit")
        ax.axhline(-lim, color="tab:red", ls="-.", lw=0.9)
        ax.set_ylabel(f"{AXES[i]} current (A)")
        _mark_faults(ax, faults)
    _finish(fig, axs, paths["motor_current"])

    # supplied mean voltage and duty
    fig, axs = _axes_grid(plt, 4, "Mean supplied voltage per 0.2 ms period (PWM schedule) and duty")
    tp, vm, du = _decimate(run.t_pwm, run.v_mean, run.duty)
    bus = p.drive.bus_voltage_V
    for i, ax in enumerate(axs):
        if len(tp):
            ax.plot(tp, vm[:, i], lw=0.8, label=f"{AXES[i]} mean voltage (V)")
            ax.plot(tp, du[:, i] * bus, lw=0.8, ls="--", label="commanded duty x DCV (V)")
        ax.axhline(bus, color="tab:red", ls="-.", lw=0.9, label=f"DCV = {bus:g} V")
        ax.axhline(-bus, color="tab:red", ls="-.", lw=0.9)
        ax.set_ylabel(f"{AXES[i]} voltage (V)")
        _mark_faults(ax, faults)
    _finish(fig, axs, paths["supply_voltage"])

    # speed command vs measured motor speed
    fig, axs = _axes_grid(plt, 4, "Speed command (D/A, scaled to motor speed) and motor speed")
    vmax = p.drive.speed_command_vmax_V
    wmax = p.motor_array("max_speed_rad_s")
    for i, ax in enumerate(axs):
        if len(run.t_cmd):
            ax.step(run.t_cmd, run.cmd_volts[:, i] / vmax * wmax[i], where="post", lw=0.9,
                    label=f"{AXES[i]} speed command")
        ax.plot(tm, _decimate(run.t_motor, run.motor_speed)[1][:, i], lw=0.9, label="motor speed")
        ax.axhline(wmax[i], color="tab:red", ls="-.", lw=0.9, label="+-Vmax = +-max motor speed")
        ax.axhline(-wmax[i], color="tab:red", ls="-.", lw=0.9)
        ax.set_ylabel(f"{AXES[i]} (rad/s motor)")
        _mark_faults(ax, faults)
    _finish(fig, axs, paths["speed_command"])
    plt.close("all")
    return paths


# --------------------------------------------------------------------------- HTML


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            if k == "faults":
                continue
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list) and all(not isinstance(x, (dict, list)) for x in d):
        rows.append((prefix, ", ".join(_fmt(x) for x in d)))
    elif isinstance(d, list):
        for j, x in enumerate(d):
            rows += _flatten(x, f"{prefix}[{j}]")
    else:
        rows.append((prefix, _fmt(d)))
    return rows


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def _html(run: RunData, run_dir: Path, pngs: dict[str, Path]) -> str:
    esc = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>SCARA run report: {esc(run_dir.name)}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1000px}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}"
        "img{max-width:100%;border:1px solid #eee;margin:0.5em 0}</style></head><body>",
        f"<h1>SCARA run report: {esc(run_dir.name)}</h1>",
        f"<p>Robot file: {esc(run.params.source)}. Duration {run.t_joint[-1] if len(run.t_joint) else 0:.4f} s, "
        f"{len(run.t_joint)} joint-state samples.</p>",
        "<h2>Summary</h2><table><tr><th>quantity</th><th>value</th></tr>",
    ]
    rows = _flatten(run.summary) if run.summary else [("(no summary.json)", "")]
    err = tcp_error_mm(run)
    if len(err):
        rows.append(("final tcp error X, Y (mm, from the bag)", f"{err[-1, 0]:+.5f}, {err[-1, 1]:+.5f}"))
    parts += [f"<tr><td>{esc(k)}</td><td>{esc(v)}</td></tr>" for k, v in rows]
    parts.append("</table>")
    parts.append("<h2>Faults</h2>")
    if run.faults:
        keys = sorted({k for f in run.faults for k in f})
        parts.append("<table><tr>" + "".join(f"<th>{esc(k)}</th>" for k in keys) + "</tr>")
        for f in run.faults:
            parts.append("<tr>" + "".join(f"<td>{esc(_fmt(f.get(k, '')))}</td>" for k in keys) + "</tr>")
        parts.append("</table>")
    else:
        parts.append("<p>none</p>")
    for name, path in pngs.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f"<h2>{esc(name.replace('_', ' '))}</h2>")
        parts.append(f"<img alt='{esc(name)}' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(run_dir: str | Path, params: RobotParams | None = None, run: RunData | None = None) -> Path:
    """Write ``run_dir/report/{*.png, index.html}``; return the HTML path.

    ``run`` (already loaded data) skips reading the bag; ``params`` overrides the robot file.
    """
    run_dir = Path(run_dir)
    run = run if run is not None else load_run(run_dir, params)
    out = run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    pngs = _plot_all(run, out)
    index = out / "index.html"
    index.write_text(_html(run, run_dir, pngs))
    return index


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/report", description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", help="run directory holding bag/ and summary.json")
    ap.add_argument("--robot", help="robot parameter file (default: RUN_DIR/robot.yaml or the paper's SCARA)")
    a = ap.parse_args(argv)
    run_dir = Path(a.run_dir)
    if not (run_dir / "bag" / "metadata.yaml").is_file():
        what = "no such directory" if not run_dir.is_dir() else "holds no recorded bag (bag/metadata.yaml)"
        print(f"error: {run_dir}: {what}; give a run directory written by scripts/simulate", file=sys.stderr)
        return 2
    try:
        params = load_robot(a.robot) if a.robot else None
    except ValueError as exc:  # ParameterError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    path = write_report(run_dir, params)
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
