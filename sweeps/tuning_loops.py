"""Closed-loop step responses of the current and speed loops (docs/gains.md, "Tuning with the simulator").

The cores composed by hand (no bag): the plant (``scara_plant.Plant``, switched or averaged PWM),
the driver's own converters, PI and PWM generator.

- current loop: rotor locked (``locked_axes``: no back emf), I_d steps i0 -> i1 A at t = 0;
  the loop runs every 0.2 ms on the current A/D, PWM to the plant. Rise time 10-90 % and
  overshoot of the true armature current I_a (plant state, sampled at the ticks).
- speed loop: the whole ``ServoDriver`` (speed A/D, pulse count, PI speed, PI current, PWM) with
  the other three axes locked, the tested axis at a configuration (theta2, payload) that sets its
  D_e; 0.2 s at zero command (Z: the integrator takes up gravity), then a speed-command step
  dw (rad/s motor) small enough that Kp dw stays at half the current limit (linear loop).
  Rise 10-90 %, overshoot and 5 % settling of the true motor speed, averaged over each 1 ms
  speed period (the pulse-count ripple is a 1-count limit cycle, reported separately).

``.venv/bin/python sweeps/tuning_loops.py [--robot FILE] [--mode switched|averaged] [--plot DIR]``
prints both tables (markdown) and optionally writes ``DIR/tuning_current_step.png`` and
``DIR/tuning_speed_step.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scara_common.converters import SpeedCommandDA, current_adc
from scara_common.params import AXES, RobotParams, load_robot
from scara_common.pi import PI
from scara_plant.plant import Plant
from scara_plant.robot import Robot
from scara_servo.driver import ServoDriver
from scara_servo.pwm import PwmGenerator

TICK_S = 2e-4

# (axis, label, theta2 rad, payload kg): the ends of each axis's D_e range and the design point
SPEED_CASES: tuple[tuple[int, str, float, float], ...] = (
    (0, "A folded, 0 kg (D_e min)", math.radians(140.0), 0.0),
    (0, "A design (theta2 90 deg, 4 kg)", math.radians(90.0), 4.0),
    (0, "A stretched, 4 kg (D_e max)", 0.0, 4.0),
    (1, "B 0 kg", 0.0, 0.0),
    (1, "B 4 kg", 0.0, 4.0),
    (2, "Z 0 kg", 0.0, 0.0),
    (2, "Z 4 kg", 0.0, 4.0),
    (3, "W 4 kg", 0.0, 4.0),
)


def step_metrics(t: np.ndarray, y: np.ndarray, y0: float, y1: float, band: float = 0.05) -> dict[str, float]:
    """Rise time 10-90 % (s, linear interpolation), overshoot (% of the step), settling into +-band (s)."""
    d = y1 - y0
    z = (y - y0) / d
    def cross(level: float) -> float:
        k = int(np.argmax(z >= level))
        if z[k] < level:
            return math.nan
        if k == 0:
            return float(t[0])
        return float(t[k - 1] + (level - z[k - 1]) / (z[k] - z[k - 1]) * (t[k] - t[k - 1]))
    out = np.flatnonzero(np.abs(z - 1.0) > band)
    settle = float(t[out[-1] + 1]) if len(out) and out[-1] + 1 < len(t) else (0.0 if not len(out) else math.nan)
    return {"rise_s": cross(0.9) - cross(0.1), "overshoot_pct": max(0.0, float(z.max() - 1.0)) * 100.0,
            "settle_s": settle}


def current_step(params: RobotParams, axis: int, i0: float, i1: float, *, mode: str = "switched",
                 pre_s: float = 0.01, post_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Locked-rotor current step of one motor: times (s, 0 = step) and the true I_a (A) at each tick."""
    g, d = params.gains, params.drive
    plant = Plant(params, mode=mode, locked_axes=range(4))
    pi = PI(g.current_kp, g.current_ki, TICK_S, d.bus_voltage_V)
    adc, pwm = current_adc(params), PwmGenerator(params)
    n_pre, n_post = round(pre_s / TICK_S), round(post_s / TICK_S)
    ts, ys = [], []
    for k in range(n_pre + n_post):
        s = plant.sense(k)
        ts.append((k - n_pre) * TICK_S)
        ys.append(plant.state[axis])
        i_d = [0.0] * 4
        i_d[axis] = i0 if k < n_pre else i1
        i_m = adc.values_list(s.current_adc)
        v = pi.step_list([i_d[i] - i_m[i] for i in range(4)])
        plant.advance(k, pwm.schedule(k, [x / d.bus_voltage_V for x in v]))
    return np.array(ts), np.array(ys)


def speed_step(params: RobotParams, axis: int, theta2: float, payload: float, dw: float, *,
               mode: str = "switched", pre_s: float = 0.2, post_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Speed-command step dw (rad/s motor) of one axis, others locked: times (s, 0 = step), motor speed."""
    q0 = np.array([0.0, theta2, 0.05 if axis == 2 else 0.0, 0.0])
    plant = Plant(params, q0=q0, payload_kg=payload, mode=mode, locked_axes=[i for i in range(4) if i != axis])
    servo = ServoDriver(params)
    da = SpeedCommandDA(params)
    n_pre, n_post = round(pre_s / TICK_S), round(post_s / TICK_S)
    ts, ys = [], []
    for k in range(n_pre + n_post):
        s = plant.sense(k)
        ts.append((k - n_pre) * TICK_S)
        ys.append(plant.state[8 + axis])
        v = None
        if k % 8 == 0:   # the axis controller's D/A, every 1.6 ms
            w = [0.0] * 4
            w[axis] = dw if k >= n_pre else 0.0
            v = da.volts(da.codes(w))
        plant.advance(k, servo.step(k, s, v))
    return np.array(ts), np.array(ys)


def position_step(params: RobotParams, axis: int, theta2: float, payload: float, n_counts: int, *,
                  mode: str = "switched", pre_s: float = 0.2, post_s: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Setpoint step of n_counts (ramped over one 16 ms period by the axis interpolation), others locked.

    The full axis controller + servo driver + plant; returns times (s, 0 = step) and the true motor
    angle in counts relative to the start (theta_m CPR / 2 pi, float).
    """
    from scara_axis.controller import AxisController
    from scara_common.kinematics import joint_to_counts
    from scara_common.records import Setpoint

    q0 = np.array([0.0, theta2, 0.05 if axis == 2 else 0.0, 0.0])
    plant = Plant(params, q0=q0, payload_kg=payload, mode=mode, locked_axes=[i for i in range(4) if i != axis])
    c0 = tuple(int(c) for c in joint_to_counts(params, q0, rounding="nearest"))
    axc = AxisController(params, start_counts=c0)
    servo = ServoDriver(params, start_counts=c0)
    cpr = params.motors[axis].counts_per_rev
    th0 = plant.state[4 + axis]
    n_pre, n_post = round(pre_s / TICK_S), round(post_s / TICK_S)
    n_pre -= n_pre % 80
    ts, ys = [], []
    z4 = (0.0, 0.0, 0.0, 0.0)
    for k in range(n_pre + n_post):
        s = plant.sense(k)
        ts.append((k - n_pre) * TICK_S)
        ys.append((plant.state[4 + axis] - th0) * cpr / (2 * math.pi))
        v = None
        if k % 8 == 0:
            sp = None
            if k % 80 == 0:
                c = list(c0)
                if k >= n_pre:
                    c[axis] += n_counts
                sp = Setpoint(k, tuple(c), payload, z4, z4)  # type: ignore[arg-type]
            v = axc.step(k, s.counts, sp).volts
        plant.advance(k, servo.step(k, s, v))
    return np.array(ts), np.array(ys)


def position_table(params: RobotParams, mode: str, n_counts: int = 100) -> list[dict[str, object]]:
    """Overshoot (counts, % of the step) and settling into +-2 counts after the 16 ms ramp."""
    rows = []
    for ax, label, th2, pl in SPEED_CASES:
        t, y = position_step(params, ax, th2, pl, n_counts, mode=mode)
        sel = t >= 0
        y0 = float(np.mean(y[(t < 0) & (t > -0.02)]))
        z = y[sel] - y0
        over = max(0.0, float(z.max()) - n_counts)
        out = np.flatnonzero(np.abs(z - n_counts) > 2.0)
        settle = float(t[sel][out[-1] + 1]) if len(out) and out[-1] + 1 < len(z) else math.nan
        rows.append({"case": label, "step_counts": n_counts, "overshoot_counts": over,
                     "overshoot_pct": over / n_counts * 100.0, "settle_2counts_s": settle})
    return rows


def speed_step_size(params: RobotParams, axis: int) -> float:
    """dw (rad/s motor) with Kp dw = half the current limit, rounded down to a whole pulse-count LSB."""
    lsb = 2 * math.pi / (params.motors[axis].counts_per_rev * 1e-3)
    dw = 0.5 * params.drive.current_limit_A[axis] / params.gains.speed_kp[axis]
    return max(1, math.floor(dw / lsb)) * lsb


def period_mean(t: np.ndarray, y: np.ndarray, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Means over consecutive n-tick windows starting at t = 0 (the speed-loop period)."""
    k0 = int(np.argmax(t >= -1e-12))
    m = (len(y) - k0) // n
    yy = y[k0:k0 + m * n].reshape(m, n).mean(axis=1)
    return t[k0:k0 + m * n:n] + (n - 1) * TICK_S / 2, yy


def current_table(params: RobotParams, mode: str) -> list[dict[str, object]]:
    rows = []
    for ax in range(4):
        lim = params.drive.current_limit_A[ax]
        for i0, i1 in ((0.0, 0.25 * lim), (0.25 * lim, 0.5 * lim)):
            t, y = current_step(params, ax, i0, i1, mode=mode)
            sel = t >= 0
            m = step_metrics(t[sel], y[sel], i0, i1)
            rows.append({"axis": AXES[ax], "step_A": f"{i0:.1f} -> {i1:.1f}", **m})
    return rows


def speed_table(params: RobotParams, mode: str) -> list[dict[str, object]]:
    rob = Robot(params)
    rows = []
    for ax, label, th2, pl in SPEED_CASES:
        dw = speed_step_size(params, ax)
        t, y = speed_step(params, ax, th2, pl, dw, mode=mode)
        y0 = float(np.mean(y[(t < 0) & (t > -0.02)]))
        tm, ym = period_mean(t, y)
        m = step_metrics(tm, ym, y0, y0 + dw)
        je = rob.effective_inertia(np.array([0.0, th2, 0.05, 0.0]), pl)[ax, ax]
        w_s = params.gains.speed_kp[ax] * params.motors[ax].kt_Nm_per_A / je
        tail = y[t > 0.06]
        rows.append({"case": label, "D_e": je, "w_s_design": w_s, "dw": dw, **m,
                     "ripple_pp": float(tail.max() - tail.min()) if len(tail) else math.nan})
    return rows


# ---------------------------------------------------------------- linear margins (continuous, exact delays)

# speed loop: pulse count = mean over the last 1 ms (0.5 ms) in the feedback path, I_d held 1 ms
# (0.5 ms) in the forward path; position loop: w_d held 1.6 ms (0.8 ms) and picked up at the
# next 1 ms speed sample (0.5 ms on average)
SPEED_FB_DELAY_S = 0.5e-3
SPEED_FW_DELAY_S = 0.5e-3
POSITION_DELAY_S = 1.3e-3


def _margins(w: np.ndarray, loop: np.ndarray) -> tuple[float, float, float]:
    """(crossover rad/s, phase margin deg, gain margin dB) of an open-loop frequency response."""
    mag = np.abs(loop)
    ph = np.unwrap(np.angle(loop))
    kc = int(np.argmax(mag < 1.0))
    wc = float(np.interp(1.0, mag[kc:kc - 2:-1], w[kc:kc - 2:-1])) if kc > 0 else math.nan
    pm = 180.0 + math.degrees(float(np.interp(wc, w, ph)))
    k180 = np.flatnonzero(ph < -math.pi)
    gm = -20.0 * math.log10(float(mag[k180[0]])) if len(k180) else math.inf
    return wc, pm, gm


def loop_margins(params: RobotParams, axis: int, d_e: float) -> dict[str, float]:
    """Speed-loop and position-loop margins of one axis at motor-side inertia d_e (kg m^2).

    Speed loop L_s = C_s(s) G_i(s) Kt e^{-s (T_fw + T_fb)} / (d_e s + f_m), C_s = Kp + Ki / s,
    G_i = w_ci / (s + w_ci) the closed current loop (w_ci = current Kp / L); position loop
    L_p = Kp_pos e^{-s T_pos} T_s(s) / s with T_s = C_s G_i Kt e^{-s T_fw} / (d_e s + f_m) / (1 + L_s).
    """
    g, m = params.gains, params.motors[axis]
    w = np.logspace(0, 5, 20000)
    s = 1j * w
    w_ci = g.current_kp[axis] / m.inductance_H
    c_s = g.speed_kp[axis] + g.speed_ki[axis] / s
    fwd = c_s * w_ci / (s + w_ci) * m.kt_Nm_per_A * np.exp(-s * SPEED_FW_DELAY_S) / (d_e * s + m.viscous_friction_Nms)
    l_s = fwd * np.exp(-s * SPEED_FB_DELAY_S)
    t_s = fwd / (1.0 + l_s)
    l_p = g.position_kp[axis] * np.exp(-s * POSITION_DELAY_S) * t_s / s
    ws, pms, gms = _margins(w, l_s)
    wp, pmp, gmp = _margins(w, l_p)
    peak = float(np.max(np.abs(l_p / (1.0 + l_p))))
    return {"w_speed": ws, "pm_speed_deg": pms, "gm_speed_dB": gms, "w_pos": wp, "pm_pos_deg": pmp,
            "gm_pos_dB": gmp, "Mp_pos": peak}


def margin_table(params: RobotParams) -> list[dict[str, object]]:
    rob = Robot(params)
    rows = []
    for ax, label, th2, pl in SPEED_CASES:
        je = float(rob.effective_inertia(np.array([0.0, th2, 0.05, 0.0]), pl)[ax, ax])
        rows.append({"case": label, "D_e": je, **loop_margins(params, ax, je)})
    return rows


def _md(rows: Sequence[dict[str, object]]) -> str:
    keys = list(rows[0])
    def f(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(f(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def plots(params: RobotParams, mode: str, out: Path, label: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(1, 4, figsize=(11, 2.6))
    for ax in range(4):
        lim = params.drive.current_limit_A[ax]
        t, y = current_step(params, ax, 0.25 * lim, 0.5 * lim, mode=mode, pre_s=0.005, post_s=0.006)
        axs[ax].plot(t * 1e3, y, lw=1)
        axs[ax].axhline(0.5 * lim, color="k", lw=0.5, ls=":")
        axs[ax].set_title(f"{AXES[ax]}: I_d {0.25 * lim:.1f} -> {0.5 * lim:.1f} A", fontsize=8)
        axs[ax].set_xlabel("t (ms)", fontsize=8)
        axs[ax].tick_params(labelsize=7)
    axs[0].set_ylabel("I_a (A)", fontsize=8)
    fig.suptitle(f"current loop, locked rotor, {mode} PWM {label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "tuning_current_step.png", dpi=80)
    plt.close(fig)
    fig, axs = plt.subplots(1, 4, figsize=(11, 2.6))
    for ax, lbl, th2, pl in SPEED_CASES:
        dw = speed_step_size(params, ax)
        t, y = speed_step(params, ax, th2, pl, dw, mode=mode, post_s=0.08)
        y0 = float(np.mean(y[(t < 0) & (t > -0.02)]))
        tm, ym = period_mean(t, y)
        axs[ax].plot(np.r_[-0.005, tm] * 1e3, (np.r_[y0, ym] - y0) / dw, lw=1, label=lbl.split(" ", 1)[1])
    for ax in range(4):
        axs[ax].axhline(1.0, color="k", lw=0.5, ls=":")
        axs[ax].set_title(f"{AXES[ax]} speed step (1 ms means)", fontsize=8)
        axs[ax].set_xlabel("t (ms)", fontsize=8)
        axs[ax].legend(fontsize=6)
        axs[ax].tick_params(labelsize=7)
    axs[0].set_ylabel("w / dw", fontsize=8)
    fig.suptitle(f"speed loop, {mode} PWM {label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "tuning_speed_step.png", dpi=80)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default=None)
    ap.add_argument("--mode", default="switched", choices=["switched", "averaged"])
    ap.add_argument("--plot", default=None)
    ap.add_argument("--label", default="")
    a = ap.parse_args(argv)
    params = load_robot(a.robot)
    print("current loop (locked rotor)\n" + _md(current_table(params, a.mode)) + "\n")
    print("speed loop\n" + _md(speed_table(params, a.mode)) + "\n")
    print("position loop (setpoint step)\n" + _md(position_table(params, a.mode)) + "\n")
    print("margins (linear, continuous with delays)\n" + _md(margin_table(params)))
    if a.plot:
        plots(params, a.mode, Path(a.plot), a.label)
    return 0


if __name__ == "__main__":
    sys.exit(main())
