"""Plots of docs/gains.md "Tuning with the simulator": position gain against margins, step overshoot, Fig. 8.

``.venv/bin/python sweeps/tuning_plots.py FIG8_KP_OUT DIR`` (FIG8_KP_OUT: the output directory of
``scripts/sweep sweeps/tuning_fig8_kp.yaml``) writes ``DIR/tuning_position_kp.png``.
Gains other than the position Kp are those of the robot file.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
from scara_common.params import load_robot
from scara_plant.robot import Robot

sys.path.insert(0, str(Path(__file__).parent))
import tuning_collect as tc  # noqa: E402
import tuning_loops as tl  # noqa: E402

KPS = (20.0, 30.0, 45.0, 60.0, 80.0, 100.0, 130.0, 150.0)


def main(argv: list[str]) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweep_out, out = Path(argv[0]), Path(argv[1])
    p = load_robot()
    rob = Robot(p)
    cases = [(label, th2, pl) for ax, label, th2, pl in tl.SPEED_CASES if ax == 0]
    pm = {c[0]: [] for c in cases}
    ov = {c[0]: [] for c in cases}
    for kp in KPS:
        q = dataclasses.replace(p, gains=dataclasses.replace(p.gains, position_kp=(kp,) * 4))
        for label, th2, pl in cases:
            je = float(rob.effective_inertia(np.array([0.0, th2, 0.0, 0.0]), pl)[0, 0])
            pm[label].append(tl.loop_margins(q, 0, je)["pm_pos_deg"])
            t, y = tl.position_step(q, 0, th2, pl, 100, mode="averaged")
            y0 = float(np.mean(y[(t < 0) & (t > -0.02)]))
            ov[label].append(max(0.0, float(y[t >= 0].max() - y0) - 100.0))
    _, rows = tc.collect(sweep_out)
    fig, axs = plt.subplots(1, 3, figsize=(11, 2.8))
    for label in pm:
        axs[0].plot(KPS, pm[label], "o-", ms=3, lw=1, label=label)
        axs[1].plot(KPS, ov[label], "o-", ms=3, lw=1, label=label)
    axs[0].axhline(60.0, color="k", lw=0.5, ls=":")
    axs[0].set_ylabel("position-loop phase margin (deg)", fontsize=8)
    axs[1].set_ylabel("overshoot of a 100-count step (%)", fontsize=8)
    for pl, mk in ((0.0, "o-"), (4.0, "s--")):
        sel = [r for r in rows if float(r["payload_kg"]) == pl and float(r["gains_si.speed_kp_A_s_per_rad[0]"]) == 0.84]
        sel.sort(key=lambda r: float(r["gains_si.position_kp_per_s[0]"]))
        x = [float(r["gains_si.position_kp_per_s[0]"]) for r in sel]
        st = [float(r["settling_time_s"]) * 1e3 for r in sel]
        axs[2].plot(x, [math.nan if math.isnan(v) else v for v in st], mk, ms=3, lw=1, label=f"Fig. 8, {pl:g} kg")
    axs[2].set_ylabel("Fig. 8 settling to 0.05 mm (ms)", fontsize=8)
    for a in axs:
        a.axvline(60.0, color="r", lw=0.6, ls=":")
        a.set_xlabel("position Kp (1/s), A axis", fontsize=8)
        a.tick_params(labelsize=7)
        a.legend(fontsize=6)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "tuning_position_kp.png", dpi=80)
    plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
