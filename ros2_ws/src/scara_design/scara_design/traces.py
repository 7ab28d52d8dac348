"""Drive-side traces of a run's bag that the report and comparison plot (the summary's definitions).

:func:`load_traces` reads ``/scara/sensors`` (encoder counts, current A/D codes, 0.2 ms),
``/scara/position_setpoint`` (S_n, 16 ms) and the first ``/scara/desired_joint_states`` sample
in one pass and returns

- the following error ``r_k - counts(k)`` (encoder counts) at the axis ticks, by
  :func:`scara_design.summary.following_error_series`: the definition whose maximum is
  summary.json's ``max_following_error_pulses``;
- the sensed armature current (A/D codes times LSB, A) at every tick, and its ripple
  (:func:`current_ripple`).

Without /scara/sensors (a run against an external drive) the following error comes from
/scara/encoder (the same counts at the axis ticks) and the current is NaN (not measured) at its stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scara_common.converters import current_adc
from scara_common.kinematics import joint_to_counts
from scara_common.params import RobotParams
from scara_common.records import TOPIC_DESIRED, TOPIC_ENCODER, TOPIC_SENSORS, TOPIC_SETPOINT
from scara_common.timebase import POSITION_TICKS, TICK_NS
from scara_record.bag import multi_joint_state_arrays

from scara_design.summary import following_error_series

__all__ = ["Traces", "load_traces", "current_ripple", "RIPPLE_WINDOW_S"]

RIPPLE_WINDOW_S = 2e-3   # moving-average window that separates the ripple from the motion's current


@dataclass
class Traces:
    """``t_fe`` (M,) s and ``fe_counts`` (M, 4) int: r_k - counts(k); ``t_sens`` (N,) s and
    ``current_A`` (N, 4): sensed armature current."""

    t_fe: np.ndarray
    fe_counts: np.ndarray
    t_sens: np.ndarray
    current_A: np.ndarray


def load_traces(bag: str | Path, params: RobotParams) -> Traces:
    """:class:`Traces` of ``bag`` (a run's ``bag/`` directory) for robot ``params``."""
    js = multi_joint_state_arrays(bag, [TOPIC_SENSORS, TOPIC_SETPOINT, TOPIC_DESIRED, TOPIC_ENCODER])
    ts, counts, _, codes = js[TOPIC_SENSORS]
    if not len(ts):   # no sensors (an external drive): the encoder counts are the axis samples, no current
        ts, counts, _, _ = js[TOPIC_ENCODER]
        codes = np.full((len(ts), 4), np.nan)   # not measured
    tsp, sp, _, _ = js[TOPIC_SETPOINT]
    _, q_des, _, _ = js[TOPIC_DESIRED]
    ticks = np.rint(ts * 1e9 / TICK_NS).astype(np.int64)
    axis = ticks % POSITION_TICKS == 0
    setpoints = {int(round(t * 1e9 / TICK_NS)): tuple(int(c) for c in row) for t, row in zip(tsp, sp, strict=True)}
    s_minus_1 = joint_to_counts(params, q_des[0], rounding="nearest") if len(q_des) else None
    fe_ticks, fe = following_error_series(ticks[axis], counts[axis], setpoints, s_minus_1)
    lsb = current_adc(params).lsb
    current = codes * lsb if codes.shape[1:] == (4,) else np.zeros((len(ts), 4))
    return Traces(fe_ticks * TICK_NS * 1e-9, fe, ts, current)


def current_ripple(t: np.ndarray, current: np.ndarray, window_s: float = RIPPLE_WINDOW_S) -> np.ndarray:
    """Per axis RMS of current minus its centred moving average over ``window_s`` (A, (4,)).

    The moving average keeps the current the motion needs (its profile changes over tens of ms);
    what is left is the pulse-count jitter of the speed loop, the current loop's response and the
    PWM-sampled ripple. Samples within half a window of either end are left out.
    """
    if len(t) < 3:
        return np.full(current.shape[1] if current.ndim == 2 else 4, np.nan)
    dt = float(np.median(np.diff(t)))
    n = max(3, int(round(window_s / dt)) | 1)          # odd window length in samples
    if len(t) <= n:
        return np.full(current.shape[1], np.nan)
    kernel = np.ones(n) / n
    half = n // 2
    out = []
    for i in range(current.shape[1]):
        avg = np.convolve(current[:, i], kernel, mode="valid")     # centred on samples half .. N-half-1
        hp = current[half:len(current) - half, i] - avg
        out.append(float(np.sqrt(np.mean(hp * hp))))
    return np.array(out)
