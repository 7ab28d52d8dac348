"""The main controller's setpoint table: exactly the plan sampled instant by instant (every shipped job)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scara_common.kinematics import joint_to_counts
from scara_common.timebase import tick_s
from scara_main.controller import MainController, from_job_file

JOBS = sorted((Path(__file__).resolve().parents[1] / "ros2_ws/src/scara_main/scara_main/jobs").glob("*.yaml"))


@pytest.mark.parametrize("job", JOBS, ids=lambda p: p.stem)
def test_table_equals_the_plan_sampled_per_instant(job: Path) -> None:
    """The table is sampled vectorised; every row must equal the scalar evaluation of the plan (bit
    equality, not approx: the bags carry these bytes), and the steps must return the rows."""
    prm, plan, main = from_job_file(job)
    p = main.period_ticks
    n = main.end_tick // p + 1
    assert main.table.rows == n
    for row in range(n):
        k = row * p
        q_now, qd_now, _ = plan.sample(tick_s(k))
        q_next = plan.sample(tick_s(k + p))[0]
        assert tuple(main.table.counts[row]) == joint_to_counts(prm, q_next, rounding="nearest"), (job.stem, row)
        assert main.table.q_des[row].tobytes() == np.asarray(q_now, float).tobytes(), (job.stem, row)
        assert main.table.qd_des[row].tobytes() == np.asarray(qd_now, float).tobytes(), (job.stem, row)
        assert main.table.payload_kg[row] == plan.payload_at(tick_s(k))
        sp = main.step(k)
        assert sp.counts == joint_to_counts(prm, q_next, rounding="nearest") and sp.q_des == tuple(q_now)
    assert not main.faults and main.status()["phase"] == "done"


def test_a_commanded_soft_limit_violation_trips_at_its_period() -> None:
    prm, plan, _ = from_job_file(JOBS[0])
    real = plan.sample

    def sample(t):   # the A axis far beyond its soft limit after t = 0.5 s
        q, qd, qdd = real(t)
        q = np.array(q, copy=True)
        q[..., 0] = np.where(np.asarray(t) > 0.5, 1e3, q[..., 0])
        return q, qd, qdd

    plan.sample = sample   # type: ignore[method-assign]
    main = MainController(prm, plan)
    n = main.end_tick // main.period_ticks + 1
    # step() trips at the first period whose END (t_k + 16 ms) is past 0.5 s: 0.5 / 0.016 = 31.25
    tripped_at = next(k for k in range(n) if (main.step(k * 80), main.tripped)[1])
    assert tripped_at == 31
    f = main.faults[0]
    assert f.tick == 31 * 80 and f.kind == "soft_limit" and f.axis == "A"
    held = main.step(32 * 80)
    assert held.counts == tuple(main.table.counts[30]) and held.qd_des == (0.0,) * 4
