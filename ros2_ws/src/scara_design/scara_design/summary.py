"""summary.json of a run, computed FROM THE BAG (both engines share it unchanged).

Keys (documented in docs/interfaces.md, "summary.json"). Per-axis values are objects keyed
``A``, ``B``, ``Z``, ``W``.

=============================== ===================================================================
engine, job, robot_file, bag    strings (paths as given)
pwm_mode                        "switched" | "averaged"
interrupted                     bool: the run stopped before its planned end tick
sim_time_s                      stamp of the last /scara/sensors sample (s); a bag without them (a
                                sweep's observation bag, scara_design.sweep.OBSERVE_TOPICS): the last
                                /scara/joint_states stamp, the same tick at a plan's end (a multiple
                                of 80 ticks, every topic publishes there)
end_tick                        its tick
wall_time_s, real_time_factor   wall time of the run (s), sim_time_s / wall_time_s
final_tcp_error_mm              |P(q_final) - P(q_target)| (Eq. 1, x y z) in mm: q_final = the last
                                /scara/joint_states, q_target = the last /scara/desired_joint_states
final_joint_error               per axis, q_target - q_final (deg; Z mm)
max_following_error_pulses      per axis, max |r_k - counts(k)| over the axis samples (k % 8 == 0; the
                                /scara/sensors of those ticks, else /scara/encoder: the same counts):
                                r_k re-derived from the recorded setpoints with the axis
                                controller's interpolation rule (docs/architecture.md, step 3),
                                S_-1 = the start position (first desired state) in counts
peak_motor_torque_nm            per axis, max |K_t I_a| of /scara/motor_states (N m)
rms_motor_torque_nm             per axis, RMS of K_t I_a over the run (N m)
rated_motor_torque_nm           per axis, the motor's rated torque (Table 3, N m)
peak_joint_speed                per axis, max |qd| of /scara/joint_states (deg/s; Z mm/s)
faults                          list of fault objects {tick, time_s, unit, axis, kind, values{},
                                message}: the ``fault[i].*`` entries of the LAST /diagnostics status
                                of each node (each status carries all of its node's faults,
                                docs/faults.md), nodes in the order main, axis, servo, plant,
                                sorted by tick (stable); then graph failures given by the caller
tripped                         bool: a protection tripped (``faults`` from the bag not empty)
message_counts                  topic -> number of messages in the bag
degraded                        only when an optional topic is missing (a run against an external
                                drive): {topic: what the summary does without it}
=============================== ===================================================================

Required topics (:data:`REQUIRED`): /scara/position_setpoint, /scara/desired_joint_states (the main
controller's) and the encoder counts, from /scara/sensors or else /scara/encoder (a drive at the
drive boundary publishes no sensors). Optional (:data:`OPTIONAL`): /scara/sensors (sim_time_s and
end_tick then come from /scara/encoder: the last 1.6 ms sample), /scara/joint_states (without it the
final errors come from the last encoder counts, exact to one count, and peak_joint_speed is null),
/scara/motor_states (without it the motor torques are null). Each missing one is named in
``degraded``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scara_common.converters import round_half_away_div
from scara_common.faults import faults_from_status
from scara_common.kinematics import counts_to_joint, forward_kinematics, joint_to_counts
from scara_common.params import AXES, RobotParams, load_robot
from scara_common.records import (
    TOPIC_DESIRED,
    TOPIC_DIAGNOSTICS,
    TOPIC_ENCODER,
    TOPIC_JOINT_STATES,
    TOPIC_MOTOR_STATES,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
)
from scara_common.timebase import INTERP_POINTS, POSITION_TICKS, TICK_NS
from scara_record import cdr as messages
from scara_record import fastread

__all__ = ["summarize", "summarize_run", "strict_json", "per_axis", "following_error_series", "following_error_pulses",
           "faults_from_diagnostics",
           "SUMMARY_FILE", "NODE_ORDER", "REQUIRED", "OPTIONAL"]

SUMMARY_FILE = "summary.json"
NODE_ORDER = ("scara_main", "scara_axis", "scara_servo", "scara_plant")
_RAD_TO_DEG = 180.0 / math.pi
#: topics summary.json cannot do without (the encoder counts: /scara/sensors or /scara/encoder)
REQUIRED = (TOPIC_SETPOINT, TOPIC_DESIRED)
#: optional topics -> what the summary does without them (``degraded``)
OPTIONAL = {
    TOPIC_SENSORS: "sim_time_s, end_tick and the following error from /scara/encoder (1.6 ms samples)",
    TOPIC_JOINT_STATES: "final_tcp_error_mm and final_joint_error from the last /scara/encoder counts "
                        "(to one count); peak_joint_speed null",
    TOPIC_MOTOR_STATES: "peak_motor_torque_nm and rms_motor_torque_nm null (no measured current)",
}


def per_axis(values: Sequence[float] | np.ndarray, ndigits: int | None = None) -> dict[str, Any]:
    """{"A": v0, "B": v1, "Z": v2, "W": v3} with Python numbers."""
    out = {}
    for name, v in zip(AXES, values, strict=True):
        v = v.item() if hasattr(v, "item") else v
        out[name] = round(v, ndigits) if ndigits is not None and isinstance(v, float) else v
    return out


def _display_units(values: np.ndarray) -> np.ndarray:
    """rad -> deg for A, B, W; m -> mm for Z."""
    return np.asarray(values, float) * np.array([_RAD_TO_DEG, _RAD_TO_DEG, 1e3, _RAD_TO_DEG])


def following_error_series(sensor_ticks: Sequence[int], sensor_counts: np.ndarray,
                           setpoints: dict[int, tuple[int, ...]],
                           initial_counts: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(ticks (M,), r_k - counts(k) (M, 4), ints) at the axis ticks (k % 8 == 0) that have a setpoint.

    r_k is the axis controller's interpolated setpoint: r_k = S_{n-1} + round((j + 1)(S_n - S_{n-1}) / 10)
    at k = n_tick + 8 j. ``sensor_ticks``/``sensor_counts`` (N, 4): the recorded encoder counts at
    axis ticks; ``setpoints``: tick -> S_n. ``initial_counts``: S_{-1} (the start position in
    counts); default: the counts of the first sample.
    """
    idx = {int(k): i for i, k in enumerate(sensor_ticks)}
    ticks: list[int] = []
    errs: list[list[int]] = []
    if not idx:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 4), dtype=np.int64)
    if initial_counts is None:
        prev = tuple(int(c) for c in sensor_counts[idx[min(idx)]])
    else:
        prev = tuple(int(c) for c in initial_counts)
    for n_tick in sorted(setpoints):
        sp = setpoints[n_tick]
        for j in range(INTERP_POINTS):
            k = n_tick + j * POSITION_TICKS
            i = idx.get(k)
            if i is None:
                continue
            c = sensor_counts[i]
            ticks.append(k)
            errs.append([prev[a] + round_half_away_div((j + 1) * (sp[a] - prev[a]), INTERP_POINTS) - int(c[a])
                         for a in range(4)])
        prev = sp
    return np.array(ticks, dtype=np.int64), np.array(errs, dtype=np.int64).reshape(-1, 4)


def following_error_pulses(sensor_ticks: Sequence[int], sensor_counts: np.ndarray,
                           setpoints: dict[int, tuple[int, ...]],
                           initial_counts: Sequence[int] | None = None) -> np.ndarray:
    """Max |r_k - counts(k)| per axis of :func:`following_error_series` (zeros if it is empty)."""
    _, err = following_error_series(sensor_ticks, sensor_counts, setpoints, initial_counts)
    return np.abs(err).max(axis=0) if len(err) else np.zeros(4)


def faults_from_diagnostics(last_status: dict[str, tuple[int, list[tuple[str, str]]]]) -> list[dict[str, Any]]:
    """summary ``faults`` from the last /diagnostics status of each node ({name: (log ns, key/values)})."""
    faults = []
    for name in (*NODE_ORDER, *sorted(set(last_status) - set(NODE_ORDER))):
        if name in last_status:
            faults.extend(faults_from_status(last_status[name][1]))
    faults.sort(key=lambda f: f.tick)   # stable: node order within a tick
    return [f.to_dict() for f in faults]


def _read(bag: Path) -> dict[str, Any]:
    """The arrays the summary needs, from one read of the bag (scara_record.fastread)."""
    axis_grid = POSITION_TICKS * TICK_NS
    wanted = (TOPIC_SENSORS, TOPIC_ENCODER, TOPIC_SETPOINT, TOPIC_JOINT_STATES, TOPIC_MOTOR_STATES, TOPIC_DESIRED,
              TOPIC_DIAGNOSTICS)
    types, counts, got = fastread.raw_messages(bag, wanted)
    none: tuple[np.ndarray, list[bytes]] = (np.zeros(0, np.int64), [])

    def column(topic: str, field: int, n: int = 4) -> np.ndarray:   # 1 = position, 2 = velocity, 3 = effort
        col = fastread.joint_state_columns(got.get(topic, none)[1])[field]
        return np.asarray(col, dtype=float).reshape(-1, n)

    sens_t, sens_raw = got.get(TOPIC_SENSORS, none)
    if TOPIC_SENSORS in types and len(sens_t):   # the axis samples (k % 8 == 0) of /scara/sensors
        idx = np.flatnonzero(sens_t % axis_grid == 0)
        axis_ticks = (sens_t[idx] // TICK_NS).tolist()
        axis_counts = np.asarray(fastread.joint_state_columns([sens_raw[i] for i in idx])[1], float).reshape(-1, 4)
        last_ns = int(sens_t.max())
    else:   # no /scara/sensors (an observation bag, a drive at the drive boundary): the encoder's
        # samples, the end from the joint states (else the last encoder sample)
        enc_t = got.get(TOPIC_ENCODER, none)[0]
        axis_ticks = (enc_t // TICK_NS).tolist()
        axis_counts = column(TOPIC_ENCODER, 1)
        js_t = got.get(TOPIC_JOINT_STATES, none)[0]
        last_ns = int(js_t.max()) if len(js_t) else int(enc_t.max()) if len(enc_t) else 0
    sp_t = got.get(TOPIC_SETPOINT, none)[0]
    sp = column(TOPIC_SETPOINT, 1)
    setpoints = {int(t) // TICK_NS: tuple(int(x) for x in row) for t, row in zip(sp_t.tolist(), sp, strict=True)}
    last_status: dict[str, tuple[int, list[tuple[str, str]]]] = {}
    diag_t, diag_raw = got.get(TOPIC_DIAGNOSTICS, none)
    ts = messages.typestore()
    for i in np.argsort(diag_t, kind="stable").tolist():   # log-time order
        t = int(diag_t[i])
        for st in ts.deserialize_cdr(diag_raw[i], types[TOPIC_DIAGNOSTICS]).status:
            kv = [(v.key, v.value) for v in st.values]   # a core status (has "faults"; not a dying node's last word)
            if any(k == "faults" for k, _ in kv) and (st.name not in last_status or t >= last_status[st.name][0]):
                last_status[st.name] = (t, kv)
    return {
        "last_sensor_ns": last_ns,
        "axis_ticks": axis_ticks,
        "axis_counts": axis_counts,
        "setpoints": setpoints,
        "q": column(TOPIC_JOINT_STATES, 1),
        "qd": column(TOPIC_JOINT_STATES, 2),
        "tau_m": column(TOPIC_MOTOR_STATES, 3),
        "q_des": column(TOPIC_DESIRED, 1),
        "counts": counts,
        "faults": faults_from_diagnostics(last_status),
    }


def summarize(
    run_dir: str | Path,
    engine: str,
    job_path: str | Path | None,
    wall_time_s: float,
    *,
    params: RobotParams | None = None,
    robot_file: str | Path | None = None,
    pwm_mode: str = "switched",
    interrupted: bool = False,
    faults: Sequence[dict[str, Any]] = (),   # graph failures (run_ros), appended after the bag's
    extra: dict[str, Any] | None = None,
    write: bool = True,
) -> dict[str, Any]:
    """Compute the summary of ``run_dir/bag`` and write ``run_dir/summary.json`` (returned as a dict)."""
    run_dir = Path(run_dir)
    bag = run_dir / "bag"
    if params is None:
        params = load_robot(robot_file) if robot_file is not None else load_robot()
    d = _read(bag)
    sim_s = d["last_sensor_ns"] / 1e9
    rated = [m.rated_torque_Nm for m in params.motors]
    peak, rms = _torque_stats(d["tau_m"])
    degraded = {t: why for t, why in OPTIONAL.items() if not d["counts"].get(t)}
    q = d["q"]
    if not len(q) and len(d["axis_counts"]):   # no joint states: the joints of the last encoder counts
        q = counts_to_joint(params, [int(x) for x in d["axis_counts"][-1]]).reshape(1, 4)
    tcp_mm, joint_err = _final_errors(params, q, d["q_des"])
    s_minus_1 = joint_to_counts(params, d["q_des"][0], rounding="nearest") if len(d["q_des"]) else None
    fe = following_error_pulses(d["axis_ticks"], d["axis_counts"], d["setpoints"], s_minus_1)
    peak_speed = _display_units(np.abs(d["qd"]).max(axis=0)) if len(d["qd"]) else np.full(4, math.nan)
    summary: dict[str, Any] = {
        "engine": engine,
        "job": str(job_path) if job_path is not None else None,
        "robot_file": str(robot_file) if robot_file is not None else params.source,
        "bag": str(bag),
        "pwm_mode": pwm_mode,
        "interrupted": bool(interrupted),
        "sim_time_s": sim_s,
        "end_tick": d["last_sensor_ns"] // TICK_NS,
        "wall_time_s": float(wall_time_s),
        "real_time_factor": sim_s / wall_time_s if wall_time_s > 0 else math.nan,
        "final_tcp_error_mm": tcp_mm,
        "final_joint_error": per_axis(joint_err),
        "max_following_error_pulses": per_axis([int(x) for x in fe]),
        "peak_motor_torque_nm": per_axis(peak),
        "rms_motor_torque_nm": per_axis(rms),
        "rated_motor_torque_nm": per_axis(rated),
        "peak_joint_speed": per_axis(peak_speed),
        "faults": d["faults"] + list(faults),
        "tripped": bool(d["faults"]),
        "message_counts": d["counts"],
    }
    if degraded and len(d["axis_ticks"]):   # a complete graph run has all of them: no key
        summary["degraded"] = degraded
    if extra:
        summary.update(extra)
    if write:
        (run_dir / SUMMARY_FILE).write_text(json.dumps(strict_json(summary), indent=2) + "\n")
    return summary


def _torque_stats(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per axis peak |K_t I_a| and its RMS over the run (N m; NaN without motor states)."""
    if not len(tau):
        return np.full(4, math.nan), np.full(4, math.nan)
    return np.abs(tau).max(axis=0), np.sqrt(np.mean(tau * tau, axis=0))


def _final_errors(params: RobotParams, q: np.ndarray, q_des: np.ndarray) -> tuple[float, np.ndarray]:
    """|P(q_final) - P(q_target)| (x y z, mm) and q_target - q_final per axis (deg; Z mm) of the last
    joint state and the last desired state (NaN without them)."""
    if not (len(q) and len(q_des)):
        return math.nan, np.full(4, math.nan)
    q_final, q_target = q[-1], q_des[-1]
    p_final = np.array(forward_kinematics(params, q_final)[:3])
    p_target = np.array(forward_kinematics(params, q_target)[:3])
    dp = p_final - p_target
    tcp_mm = math.sqrt(float(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2])) * 1e3   # no BLAS: same bits anywhere
    return tcp_mm, _display_units(q_target - q_final)


def summarize_run(result: Any, **kw: Any) -> dict[str, Any]:
    """:func:`summarize` of an in-process run (``scara_engine.inprocess.RunResult``): writes summary.json,
    keeps it as ``result.summary`` and returns it."""
    result.summary = summarize(result.run_dir, result.engine, result.job_path, result.wall_time_s, params=result.params,
                     robot_file=result.robot_file, pwm_mode=result.pwm_mode, interrupted=result.interrupted, **kw)
    return result.summary


def strict_json(x: Any) -> Any:
    """NaN/inf -> None (strict JSON)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict_json(v) for v in x]
    return x
