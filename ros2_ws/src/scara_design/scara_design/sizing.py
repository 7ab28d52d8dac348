"""Motor sizing along the planned trajectory (Section V, Fig. 7; Conclusions: "peak and rated torques").

``scripts/size JOB.yaml [--payload KG] [--out DIR]``. Open loop: the job's plan is sampled every
1 ms and each motor's required torque follows from Eq. (12) (``Robot.motor_torque``):

    tau_m = J_m n qdd + F_m n qd + (D(q) qdd + H(q, qd) + G(q)) / n

with F_m the lumped motor, transmission and link-side viscous losses of :mod:`scara_plant.actuator`.
Per axis: peak and RMS torque (RMS over the whole job, dwell included) against the rated torque,
peak torque against the peak capacity ``current_limit * K_t``, peak motor speed against the rated
speed, peak mechanical power ``tau_m w_m``, and the armature voltage ``R tau_m / K_t + K_b w_m``
(Eqs. 8-10, L di/dt neglected) against the bus. Verdict (:func:`verdict`): ``over peak`` if the
peak exceeds the capacity, else ``over rated RMS`` if the RMS exceeds the rated torque, else ``fits``.

Gear ratio for minimum peak torque: with the joint motion fixed, Eq. (12) splits into a part that
grows with n and one that falls with it (inertia matching),

    tau_m(n, t) = a(t) n + c(t) / n,   a = J_m qdd + (f_m + b_gear) qd,   c = D qdd + H + G + b_joint qd,

so ``peak(n) = max_t |a n + c / n|`` is scanned over ``n in [n0 / 10, 10 n0]`` (log grid, refined
around the best point); ``n_opt`` and its peak torque are reported (``n_opt_at_bound`` when the
minimum is at the edge of the scan, e.g. a pure holding load).
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scara_common import inputfile
from scara_common.inputfile import InputError
from scara_common.params import AXES, RobotParams, load_robot
from scara_main.job import Job, JobError, load_job, load_job_params
from scara_main.planner import Plan
from scara_plant.robot import Robot

from scara_design.figures import plt

__all__ = [
    "AxisSizing",
    "SizingResult",
    "verdict",
    "speed_verdict",
    "torque_profiles",
    "gear_scan",
    "size_trajectory",
    "sample_plan",
    "job_with",
    "load_plan",
    "size_job",
    "write_outputs",
    "main",
]

SAMPLE_MS = 1  # plan sampling period (ms)
GEAR_SCAN_DECADES = 1.0  # scan n0 * 10**[-1, +1]
GEAR_SCAN_POINTS = 801


@dataclass(frozen=True)
class AxisSizing:
    """Sizing of one axis (SI: N m, rad/s, W, V; gear ratio rad/rad, Z rad/m)."""

    axis: str
    peak_torque_Nm: float
    rms_torque_Nm: float
    rated_torque_Nm: float
    peak_capacity_Nm: float
    peak_ratio: float              # peak / peak capacity
    rms_ratio: float               # rms / rated
    peak_speed_rad_s: float
    rated_speed_rad_s: float
    speed_ratio: float             # peak speed / rated speed
    peak_power_W: float
    rated_power_W: float
    peak_voltage_V: float
    bus_voltage_V: float
    verdict: str
    speed_verdict: str
    gear_ratio: float
    n_opt: float
    n_opt_peak_torque_Nm: float
    n_opt_at_bound: bool


@dataclass
class SizingResult:
    """Profiles (time (N,), per-axis (N, 4)) and the per-axis table."""

    t_s: np.ndarray
    torque_Nm: np.ndarray
    speed_rad_s: np.ndarray
    power_W: np.ndarray
    axes: list[AxisSizing]
    gear_scans: list[tuple[np.ndarray, np.ndarray]]  # per axis (n grid, peak torque)
    payload_kg: np.ndarray


def verdict(peak_Nm: float, rms_Nm: float, rated_Nm: float, capacity_Nm: float) -> str:
    """``"over peak"`` if peak > capacity, else ``"over rated RMS"`` if rms > rated, else ``"fits"``."""
    if peak_Nm > capacity_Nm:
        return "over peak"
    if rms_Nm > rated_Nm:
        return "over rated RMS"
    return "fits"


def speed_verdict(peak_speed: float, rated_speed: float, peak_voltage: float, bus_voltage: float) -> str:
    """``"over bus voltage"`` if R I + K_b w exceeds DCV, else ``"over rated speed"``, else ``"fits"``."""
    if peak_voltage > bus_voltage:
        return "over bus voltage"
    if peak_speed > rated_speed:
        return "over rated speed"
    return "fits"


def torque_profiles(robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, payload_kg: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau_m by Eq. 12, a, c) of samples (N, 4): ``tau_m = a n + c / n`` (see module docstring)."""
    act = robot.actuators
    n = act.n
    f_motor_gear = act.fm - act.b_joint / n**2
    tau = np.empty_like(q)
    c = np.empty_like(q)
    for k in range(len(q)):
        tau[k] = robot.motor_torque(q[k], qd[k], qdd[k], payload_kg=float(payload_kg[k]))
        c[k] = robot.link_torque(q[k], qd[k], qdd[k], payload_kg=float(payload_kg[k]))
    a = act.jm * qdd + f_motor_gear * qd
    return tau, a, c


def gear_scan(a: np.ndarray, c: np.ndarray, n0: float, points: int = GEAR_SCAN_POINTS
              ) -> tuple[np.ndarray, np.ndarray, float, float, bool]:
    """Peak |a n + c / n| over a log grid of n around ``n0``: (grid, peaks, n_opt, peak at n_opt, at_bound)."""
    grid = n0 * np.logspace(-GEAR_SCAN_DECADES, GEAR_SCAN_DECADES, points)
    peaks = np.max(np.abs(np.outer(grid, a) + np.outer(1.0 / grid, c)), axis=1)
    j = int(np.argmin(peaks))
    at_bound = j in (0, points - 1)
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, points - 1)]
    fine = np.linspace(lo, hi, 201)
    fpeaks = np.max(np.abs(np.outer(fine, a) + np.outer(1.0 / fine, c)), axis=1)
    k = int(np.argmin(fpeaks))
    return grid, peaks, float(fine[k]), float(fpeaks[k]), at_bound


def size_trajectory(params: RobotParams, t_s: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    payload_kg: float | np.ndarray = 0.0) -> SizingResult:
    """Size every motor for joint samples (t (N,), q, qd, qdd (N, 4)) carrying ``payload_kg`` (scalar or (N,))."""
    robot = Robot(params)
    q, qd, qdd = (np.asarray(x, float).reshape(-1, 4) for x in (q, qd, qdd))
    t_s = np.asarray(t_s, float)
    payload = np.broadcast_to(np.asarray(payload_kg, float), t_s.shape).copy()
    tau, a, c = torque_profiles(robot, q, qd, qdd, payload)
    n = robot.actuators.n
    w = qd * n
    power = tau * w
    kt, kb, r = (params.motor_array(x) for x in ("kt_Nm_per_A", "kb_V_s_per_rad", "resistance_ohm"))
    volts = r * tau / kt + kb * w
    bus = params.drive.bus_voltage_V
    axes, scans = [], []
    for i, m in enumerate(params.motors):
        peak = float(np.max(np.abs(tau[:, i]))) if len(tau) else 0.0
        rms = float(np.sqrt(np.mean(tau[:, i] ** 2))) if len(tau) else 0.0
        cap = params.drive.current_limit_A[i] * m.kt_Nm_per_A
        pk_w = float(np.max(np.abs(w[:, i]))) if len(w) else 0.0
        pk_v = float(np.max(np.abs(volts[:, i]))) if len(w) else 0.0
        moving = bool(np.any(qd[:, i] != 0.0))
        if moving:
            grid, peaks, n_opt, n_peak, at_bound = gear_scan(a[:, i], c[:, i], float(n[i]))
        else:
            grid, peaks, n_opt, n_peak, at_bound = np.zeros(0), np.zeros(0), math.nan, math.nan, False
        scans.append((grid, peaks))
        axes.append(AxisSizing(
            axis=AXES[i], peak_torque_Nm=peak, rms_torque_Nm=rms, rated_torque_Nm=m.rated_torque_Nm,
            peak_capacity_Nm=cap, peak_ratio=peak / cap, rms_ratio=rms / m.rated_torque_Nm,
            peak_speed_rad_s=pk_w, rated_speed_rad_s=m.rated_speed_rad_s, speed_ratio=pk_w / m.rated_speed_rad_s,
            peak_power_W=float(np.max(np.abs(power[:, i]))) if len(w) else 0.0, rated_power_W=m.rated_power_W,
            peak_voltage_V=pk_v, bus_voltage_V=bus,
            verdict=verdict(peak, rms, m.rated_torque_Nm, cap),
            speed_verdict=speed_verdict(pk_w, m.rated_speed_rad_s, pk_v, bus),
            gear_ratio=float(n[i]), n_opt=n_opt, n_opt_peak_torque_Nm=n_peak, n_opt_at_bound=at_bound,
        ))
    return SizingResult(t_s, tau, w, power, axes, scans, payload)


def sample_plan(sample: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]], duration_s: float,
                period_ms: int = SAMPLE_MS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample ``sample(t) -> (q, qd, qdd)`` at t_k = k * period (k integer, never accumulated) up to ``duration_s``."""
    n = int(math.floor(duration_s * 1000.0 / period_ms + 1e-9)) + 1
    t = np.arange(n) * (period_ms * 1e-3)
    q, qd, qdd = (np.empty((n, 4)) for _ in range(3))
    for k in range(n):
        q[k], qd[k], qdd[k] = (np.asarray(x, float) for x in sample(float(t[k])))
    return t, q, qd, qdd


def job_with(job: Job, *, payload_kg: float | None = None, speed_pct: float | None = None,
             accel_pct: float | None = None) -> Job:
    """A copy of a :class:`scara_main.job.Job` with payload / speed % / accel % set for every motion."""
    changes = {k: v for k, v in (("payload_kg", payload_kg), ("speed_pct", speed_pct), ("accel_pct", accel_pct))
               if v is not None}
    if not changes:
        return job
    for k, v in changes.items():
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
            raise JobError(job.path, None, k, f"must be a finite number >= 0, got {v!r}")
    if "payload_kg" in changes and changes["payload_kg"] > job.params.max_payload_kg:
        raise JobError(job.path, None, "payload_kg",
                       f"payload {changes['payload_kg']} kg exceeds the robot's {job.params.max_payload_kg} kg")
    for k in ("speed_pct", "accel_pct"):
        if k in changes and not 0 < changes[k] <= 100:
            raise JobError(job.path, None, k, f"must be in (0, 100], got {changes[k]}")
    return replace(job, motions=tuple(replace(m, **{k: float(v) for k, v in changes.items()}) for m in job.motions))


def load_plan(job_path: str | Path, params: RobotParams | None = None, payload_kg: float | None = None
              ) -> tuple[Plan, Job]:
    """(Plan, Job) of a job file checked against ``params`` (default: the job's robot), payload overridden."""
    params = params or load_job_params(job_path)
    job = job_with(load_job(job_path, params), payload_kg=payload_kg)
    return Plan(params, job), job


def size_job(job_path: str | Path, payload_kg: float | None = None, params: RobotParams | None = None
             ) -> SizingResult:
    """Size the motors for a job file over its motions and dwells (sampled every 1 ms);
    ``payload_kg`` overrides the payload of every motion; ``params`` default: the job's robot."""
    plan, _ = load_plan(job_path, params, payload_kg)
    t, q, qd, qdd = sample_plan(plan.sample, plan.duration_s)
    payload = np.array([plan.payload_at(float(x)) for x in t])
    return size_trajectory(plan.params, t, q, qd, qdd, payload)


# --------------------------------------------------------------------------- output

COLUMNS = tuple(AxisSizing.__dataclass_fields__)


def _opt_cells(a: AxisSizing) -> str:
    """The n_opt and peak-at-n_opt columns of :func:`table_text` ("-" for an axis that does not move)."""
    if not math.isfinite(a.n_opt):
        return f"{'-':>9} {'-':>9}"
    return f"{a.n_opt:9.2f}{'*' if a.n_opt_at_bound else ' '}{a.n_opt_peak_torque_Nm:9.4f}"


def _finite_or_none(row: dict[str, Any]) -> dict[str, Any]:
    """NaN (n_opt of an axis that does not move) as None: JSON null, an empty CSV cell."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def table_text(res: SizingResult) -> str:
    """Fixed-width table of the per-axis results."""
    hdr = (f"{'axis':4} {'peak Nm':>9} {'cap Nm':>8} {'rms Nm':>8} {'rated Nm':>8} {'peak w':>8} "
           f"{'rated w':>8} {'peak V':>7} {'n':>8} {'n_opt':>9} {'pk@n_opt':>9}  verdict / speed")
    lines = [hdr, "-" * len(hdr)]
    for a in res.axes:
        lines.append(
            f"{a.axis:4} {a.peak_torque_Nm:9.4f} {a.peak_capacity_Nm:8.4f} {a.rms_torque_Nm:8.4f} "
            f"{a.rated_torque_Nm:8.4f} {a.peak_speed_rad_s:8.1f} {a.rated_speed_rad_s:8.1f} {a.peak_voltage_V:7.1f} "
            f"{a.gear_ratio:8.1f} {_opt_cells(a)}  {a.verdict} / {a.speed_verdict}")
    lines.append("torque N m at the motor shaft, speed rad/s motor; * = n_opt at the edge of the scan; "
                 "- = the axis does not move (no gear scan)")
    return "\n".join(lines)


def write_outputs(res: SizingResult, out: str | Path) -> dict[str, Path]:
    """Write ``sizing.csv``, ``sizing.json``, ``sizing.png`` (profiles), ``gear_scan.png`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {k: out / f for k, f in (("csv", "sizing.csv"), ("json", "sizing.json"), ("png", "sizing.png"),
                                     ("gear_png", "gear_scan.png"))}
    _write_tables(res, paths["csv"], paths["json"])
    pyplot = plt()
    _plot_profiles(pyplot, res, paths["png"])
    _plot_gear_scan(pyplot, res, paths["gear_png"])
    return paths


def _write_tables(res: SizingResult, csv_path: Path, json_path: Path) -> None:
    """The per-axis table as CSV and JSON (NaN as empty cell / null)."""
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for a in res.axes:
            w.writerow(_finite_or_none(asdict(a)))
    json_path.write_text(json.dumps({"axes": [_finite_or_none(asdict(a)) for a in res.axes],
                                     "duration_s": float(res.t_s[-1]) if len(res.t_s) else 0.0,
                                     "sample_period_s": SAMPLE_MS * 1e-3}, indent=2))


def _plot_profiles(pyplot, res: SizingResult, path: Path) -> None:
    """Required torque, motor speed and mechanical power per axis against their rated values."""
    fig, axs = pyplot.subplots(4, 3, figsize=(14, 10), sharex=True)
    fig.suptitle("Required motor torque, speed and power along the planned trajectory (Eq. 12)")
    for i, a in enumerate(res.axes):
        ax = axs[i, 0]
        ax.plot(res.t_s, res.torque_Nm[:, i], lw=1, label="required torque")
        for sgn in (1, -1):
            ax.axhline(sgn * a.rated_torque_Nm, color="tab:orange", ls="--", lw=0.9, label="rated" if sgn > 0 else None)
            ax.axhline(sgn * a.peak_capacity_Nm, color="tab:red", ls="-.", lw=0.9,
                       label="peak capacity" if sgn > 0 else None)
        ax.axhline(a.rms_torque_Nm, color="tab:green", ls=":", lw=1, label=f"RMS {a.rms_torque_Nm:.3f}")
        ax.set_ylabel(f"{a.axis} torque (N m)")
        ax.set_title(f"{a.axis}: {a.verdict}", fontsize=9)
        ax = axs[i, 1]
        ax.plot(res.t_s, res.speed_rad_s[:, i], lw=1, label="motor speed")
        ax.axhline(a.rated_speed_rad_s, color="tab:orange", ls="--", lw=0.9, label="rated")
        ax.axhline(-a.rated_speed_rad_s, color="tab:orange", ls="--", lw=0.9)
        ax.set_ylabel(f"{a.axis} speed (rad/s)")
        ax.set_title(f"{a.axis}: {a.speed_verdict}", fontsize=9)
        ax = axs[i, 2]
        ax.plot(res.t_s, res.power_W[:, i], lw=1, label="mechanical power $\\tau_m \\omega_m$")
        ax.axhline(a.rated_power_W, color="tab:orange", ls="--", lw=0.9, label="rated output")
        ax.set_ylabel(f"{a.axis} power (W)")
        for ax in axs[i]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=6, loc="best")
    for ax in axs[-1]:
        ax.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    pyplot.close(fig)


def _plot_gear_scan(pyplot, res: SizingResult, path: Path) -> None:
    """Peak motor torque against the gear ratio per moving axis, n and n_opt marked."""
    fig, axs = pyplot.subplots(1, 4, figsize=(14, 3.5))
    fig.suptitle("Peak motor torque against gear ratio (same joint motion)")
    for ax, a, (grid, peaks) in zip(axs, res.axes, res.gear_scans, strict=True):
        if len(grid):
            ax.loglog(grid, peaks, lw=1, label="peak |tau_m|")
            ax.axvline(a.gear_ratio, color="tab:gray", ls="--", lw=0.9, label=f"n = {a.gear_ratio:g}")
            ax.plot(a.n_opt, a.n_opt_peak_torque_Nm, "o", color="tab:red", label=f"n_opt = {a.n_opt:.4g}")
            ax.axhline(a.peak_capacity_Nm, color="tab:red", ls="-.", lw=0.9, label="peak capacity")
            ax.legend(fontsize=6)
        else:
            ax.text(0.5, 0.5, "axis does not move", ha="center", transform=ax.transAxes)
        ax.set_title(a.axis)
        ax.set_xlabel("gear ratio n (Z: rad/m)")
        ax.set_ylabel("peak torque (N m)")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    pyplot.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = inputfile.ArgumentParser(prog="scripts/size", description="Motor sizing along a job's planned trajectory",
                                 epilog=inputfile.exit_status_help())
    ap.add_argument("job", help="job YAML")
    ap.add_argument("--payload", type=float, default=None, help="payload (kg) for every motion (overrides the job)")
    ap.add_argument("--robot", default=None,
                    help="robot parameter file (default: the job's robot, else the paper's SCARA)")
    ap.add_argument("--out", default=None, help="output directory (default: sizing/<job name>)")
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out is not None else Path("sizing") / Path(a.job).stem
    try:  # every input problem: exit 2 before anything is written
        if a.payload is not None and not (math.isfinite(a.payload) and a.payload >= 0):
            raise InputError("", None, "--payload", f"must be a finite number >= 0 (kg), got {a.payload}")
        inputfile.check_output_dir(a.out if a.out is not None else out, "--out")
        params = load_robot(a.robot) if a.robot else None
        res = size_job(a.job, a.payload, params)
        inputfile.make_output_dir(out, "--out")
    except InputError as exc:  # ParameterError, JobError, PlanError, options, --out
        print(f"error: {exc}", file=sys.stderr)
        return 2
    paths = write_outputs(res, out)
    print(table_text(res))
    for p in paths.values():
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
