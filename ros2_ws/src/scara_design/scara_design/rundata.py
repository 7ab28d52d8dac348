"""A recorded run as time series, and the analysis the report, the comparison and the sweeps share.

:func:`load_run` reads ``RUN_DIR/bag`` and ``RUN_DIR/summary.json`` into a :class:`RunData`. The
desired state arrives every 16 ms; :func:`desired_at` interpolates it to other stamps (cubic
Hermite of (q_des, qd_des) for position, linear for velocity). The TCP error is Eq. (1) of the
desired minus the actual joints (:func:`tcp_error_mm`, :func:`tcp_error_norm_mm`); the settling
time is when its norm enters a band for good after the last motion (:func:`settling_time`,
:func:`motion_end_s`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scara_common import msgfields as wire
from scara_common.kinematics import counts_to_joint
from scara_common.params import RobotParams, load_robot
from scara_common.records import (
    TOPIC_DESIRED,
    TOPIC_ENCODER,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_PWM,
    TOPIC_SPEED_COMMAND,
)
from scara_common.timebase import TICK_NS
from scara_main.job import load_job
from scara_main.planner import Plan
from scara_plant.model import averaged_voltage
from scara_record import cdr, fastcdr
from scara_record.bag import multi_joint_state_arrays

__all__ = ["RunData", "load_run", "run_plan", "hermite", "desired_at", "fk_xy", "fk_xyz", "tcp_error_mm",
           "tcp_error_norm_mm", "moving_axes", "motion_end_s", "settling_time"]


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
    #: series derived from other topics because the bag lacks their own (a run against an external
    #: drive): name -> how, e.g. {"q": "/scara/encoder counts (1.6 ms)"}
    derived: dict[str, str] = field(default_factory=dict)

    @property
    def faults(self) -> list[dict[str, Any]]:
        f = self.summary.get("faults", [])
        return list(f) if isinstance(f, list) else []


# --------------------------------------------------------------------------- loading


def _params_for(run_dir: Path, summary: dict[str, Any]) -> RobotParams:
    for cand in (run_dir / "robot.yaml", summary.get("robot_file"), summary.get("params_file")):
        if cand and Path(cand).is_file():
            return load_robot(cand)
    return load_robot()


def load_run(run_dir: str | Path, params: RobotParams | None = None) -> RunData:
    """Read ``run_dir/bag`` and ``run_dir/summary.json`` (optional) into a :class:`RunData`.

    /scara/pwm is read as raw CDR (:func:`scara_record.fastcdr.pwm_from_bytes`); its mean voltage per
    period is the plant's averaged-mode voltage (:func:`scara_plant.model.averaged_voltage`).
    """
    run_dir = Path(run_dir)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    params = params or _params_for(run_dir, summary)
    dcv = params.drive.bus_voltage_V
    t_cmd, volts, t_pwm, duty, vm = [], [], [], [], []

    def other(topic: str, _log_ns: int, msg: Any) -> None:
        if topic == TOPIC_SPEED_COMMAND:
            sc = wire.decode_speed_command(msg)
            t_cmd.append(sc.tick * TICK_NS * 1e-9)
            volts.append(sc.volts)
        else:   # raw CDR: the template codec, the generic decoder for any other layout
            s = fastcdr.pwm_from_bytes(msg)
            if s is None:
                s = wire.decode_pwm(cdr.deserialize(msg, wire.TOPIC_TYPES[TOPIC_PWM]))
            t_pwm.append(s.tick * TICK_NS * 1e-9)
            duty.append(s.duty)
            vm.append(averaged_voltage(s, dcv, TICK_NS))

    js = multi_joint_state_arrays(run_dir / "bag", [TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_DESIRED,
                                                    TOPIC_ENCODER],
                                  [TOPIC_SPEED_COMMAND, TOPIC_PWM], other, raw_others=[TOPIC_PWM])
    tj, qj, qdj, _ = js[TOPIC_JOINT_STATES]
    derived: dict[str, str] = {}
    if not len(tj) and len(js[TOPIC_ENCODER][0]):   # no joint states (an external drive): from the encoder
        tj, qj, qdj = _joints_from_encoder(params, js[TOPIC_ENCODER][0], js[TOPIC_ENCODER][1])
        derived = {"q": f"{TOPIC_ENCODER} counts (1.6 ms, one count resolution)",
                   "qd": f"difference of consecutive {TOPIC_ENCODER} samples"}
    tm, _, wm, taum = js[TOPIC_MOTOR_STATES]
    tdes, qdes, qddes, _ = js[TOPIC_DESIRED]
    return RunData(
        params=params,
        t_joint=tj, q=qj, qd=qdj, t_motor=tm, motor_speed=wm, motor_torque=taum,
        t_des=tdes, q_des=qdes, qd_des=qddes,
        t_cmd=np.asarray(t_cmd), cmd_volts=np.asarray(volts, float).reshape(-1, 4),
        t_pwm=np.asarray(t_pwm), duty=np.asarray(duty, float).reshape(-1, 4),
        v_mean=np.asarray(vm, float).reshape(-1, 4),
        summary=summary, derived=derived,
    )


def _joints_from_encoder(params: RobotParams, t: np.ndarray, counts: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, qd) from encoder samples: q of the counts, qd the backward difference (0 at the first)."""
    q = np.array([counts_to_joint(params, [int(x) for x in row]) for row in counts]).reshape(-1, 4)
    qd = np.zeros_like(q)
    if len(t) > 1:
        qd[1:] = np.diff(q, axis=0) / np.diff(t)[:, None]
    return t, q, qd


def run_plan(run_dir: Path, summary: dict[str, Any], params: RobotParams) -> Plan | None:
    """The run's :class:`scara_main.planner.Plan` from ``run_dir/job.yaml`` (else summary ``job``) and
    ``params``, None when no job file is there (a sweep run) or it no longer plans."""
    for cand in (run_dir / "job.yaml", summary.get("job")):
        if cand and Path(cand).is_file():
            try:
                return Plan(params, load_job(cand, params))
            except (OSError, ValueError):
                return None
    return None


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


def fk_xyz(params: RobotParams, q: np.ndarray) -> np.ndarray:
    """Tool (x, y, z) in m of joint samples q (N, 4), Eq. (1)."""
    return np.column_stack([fk_xy(params, q), -params.d2_m - q[:, 2]])


def tcp_error_mm(run: RunData) -> np.ndarray:
    """End-effector error FK(desired) - FK(actual) in mm, (N, 2) at the joint-state stamps."""
    q_des, _ = desired_at(run, run.t_joint)
    return (fk_xy(run.params, q_des) - fk_xy(run.params, run.q)) * 1e3


def tcp_error_norm_mm(run: RunData, plan: Plan | None = None) -> np.ndarray:
    """|P(q_des(t)) - P(q(t))| (x, y, z) in mm at the joint-state stamps; q_des from the plan when
    given (the sweep's ``settling_time_s`` definition), else the interpolated desired states."""
    if not len(run.t_joint):
        return np.zeros(0)
    q_des = plan.sample(run.t_joint)[0] if plan is not None else desired_at(run, run.t_joint)[0]
    return np.linalg.norm(fk_xyz(run.params, q_des) - fk_xyz(run.params, run.q), axis=1) * 1e3


def moving_axes(run: RunData, tol: float = 1e-9) -> list[int]:
    """Axes whose desired position changes during the run (all four if none does)."""
    span = np.ptp(run.q_des, axis=0) if len(run.q_des) else np.zeros(4)
    axes = [i for i in range(4) if span[i] > tol]
    return axes or [0, 1, 2, 3]


def motion_end_s(run: RunData, plan: Plan | None = None) -> float:
    """End (s) of the last motion: from the plan when given (``Plan.segment_bounds``), else the first
    desired sample from which the desired state stays at its final value (16 ms resolution)."""
    if plan is not None and plan.segment_bounds():
        return plan.segment_bounds()[-1][1] * TICK_NS * 1e-9
    if len(run.q_des) < 2:
        return float(run.t_des[0]) if len(run.t_des) else 0.0
    moving = np.any(np.abs(run.q_des - run.q_des[-1]) > 1e-12, axis=1)
    idx = np.flatnonzero(moving)
    return float(run.t_des[idx[-1] + 1]) if len(idx) else float(run.t_des[0])


def settling_time(t: np.ndarray, err_mm: np.ndarray, t_end_motion: float, band_mm: float) -> float:
    """Time (s) after ``t_end_motion`` at which ``err_mm`` (at stamps ``t``) enters ``band_mm`` for
    good: 0 if it is inside from the motion end on, NaN if it is outside at the end (or empty)."""
    if not len(err_mm) or err_mm[-1] > band_mm:
        return math.nan
    out = np.flatnonzero((t >= t_end_motion - 1e-12) & (err_mm > band_mm))
    return float(t[out[-1] + 1] - t_end_motion) if len(out) else 0.0
