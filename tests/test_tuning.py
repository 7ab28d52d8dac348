"""The gains of the robot file meet the margins docs/gains.md ("Tuning with the simulator") states.

Linear margins (continuous model with the loop delays) over each axis's D_e range, and short
closed-loop step responses of the cores (switched PWM) for the current and position loops.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scara_common.params import load_robot
from scara_plant.robot import Robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sweeps"))
import tuning_loops as tl  # noqa: E402

P = load_robot()
ROB = Robot(P)


def de_range(axis: int) -> tuple[float, float]:
    """Min and max motor-side inertia of one axis over theta2 in +-140 deg and payload 0 / 4 kg."""
    vals = [ROB.effective_inertia(np.array([0.0, th2, 0.05, 0.0]), pl)[axis, axis]
            for th2 in np.radians(np.linspace(0.0, 140.0, 15)) for pl in (0.0, P.max_payload_kg)]
    return float(min(vals)), float(max(vals))


def test_margins_of_a_pure_integrator_with_delay() -> None:
    # L = w0 / s e^{-s T}: crossover w0, PM = 90 deg - w0 T, phase -180 deg at w = pi / (2 T)
    w = np.logspace(0, 5, 20000)
    w0, t = 100.0, 2e-3
    wc, pm, gm = tl._margins(w, w0 / (1j * w) * np.exp(-1j * w * t))
    assert wc == pytest.approx(w0, rel=1e-3)
    assert pm == pytest.approx(90.0 - math.degrees(w0 * t), abs=0.1)
    assert gm == pytest.approx(-20 * math.log10(w0 / (math.pi / (2 * t))), abs=0.05)


@pytest.mark.parametrize("axis", range(4))
def test_speed_and_position_margins_over_the_inertia_range(axis: int) -> None:
    for d_e in de_range(axis):
        m = tl.loop_margins(P, axis, d_e)
        assert m["pm_speed_deg"] >= 50.0 and m["gm_speed_dB"] >= 10.0, (axis, d_e, m)
        assert m["pm_pos_deg"] >= 55.0 and m["gm_pos_dB"] >= 12.0, (axis, d_e, m)
        # the position loop stays well inside the speed loop
        assert m["w_pos"] < 0.6 * m["w_speed"], (axis, d_e, m)


@pytest.mark.parametrize("axis", range(4))
def test_current_step_locked_rotor(axis: int) -> None:
    lim = P.drive.current_limit_A[axis]
    i0, i1 = 0.25 * lim, 0.5 * lim
    t, y = tl.current_step(P, axis, i0, i1, mode="switched", pre_s=0.004, post_s=0.004)
    m = tl.step_metrics(t[t >= 0], y[t >= 0], i0, i1)
    # design: crossover Kp / L; a first-order loop rises 10-90 % in ln(9) L / Kp
    rise_design = math.log(9.0) * P.motors[axis].inductance_H / P.gains.current_kp[axis]
    assert m["overshoot_pct"] < 5.0
    assert 0.5 * rise_design < m["rise_s"] < 1.5 * rise_design
    assert abs(y[-1] - i1) < 0.05 * (i1 - i0)


def test_position_step_overshoot_at_the_heaviest_a_axis() -> None:
    # A stretched (theta2 = 0) with 4 kg: the slowest speed loop, the least position-loop margin
    t, y = tl.position_step(P, 0, 0.0, P.max_payload_kg, 100, mode="switched", pre_s=0.032, post_s=0.15)
    y0 = float(np.mean(y[(t < 0) & (t > -0.01)]))
    z = y[t >= 0] - y0
    assert z.max() - 100.0 < 8.0          # < 8 % of the step
    assert abs(z[-1] - 100.0) <= 2.0      # within 2 counts 150 ms after the step
