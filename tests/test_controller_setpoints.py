"""MainController.setpoints: exactly what repeated step() returns (every shipped job, LIN/CIRC included)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scara_main.controller import from_job_file

JOBS = sorted((Path(__file__).resolve().parents[1] / "ros2_ws/src/scara_main/scara_main/jobs").glob("*.yaml"))


@pytest.mark.parametrize("job", JOBS, ids=lambda p: p.stem)
def test_setpoints_equal_repeated_step(job: Path) -> None:
    prm, plan, main = from_job_file(job)
    _, _, ref = from_job_file(job, prm)
    n = main.end_tick // main.period_ticks + 1
    table = main.setpoints(n)
    assert table is not None
    kinds = {s.kind for s in plan.segments}
    for k in range(n):
        sp = ref.step(k * ref.period_ticks)
        assert int(table.ticks[k]) == sp.tick
        assert tuple(int(c) for c in table.counts[k]) == sp.counts
        assert float(table.payload_kg[k]) == sp.payload_kg
        # bit equality (not approx): the fast engine writes these bytes
        assert table.q_des[k].tobytes() == np.array(sp.q_des).tobytes(), (job.stem, k, kinds)
        assert table.qd_des[k].tobytes() == np.array(sp.qd_des).tobytes(), (job.stem, k, kinds)
        if k % 25 == 0:
            assert main.status_at(sp.tick) == ref.status()
    # left as after the steps: the same status and the same held setpoint
    assert main.status() == ref.status()
    assert main._held == ref._held
    assert main.setpoints(n) is None   # not in the initial state any more


def test_setpoints_refuse_a_commanded_soft_limit_violation() -> None:
    _, plan, main = from_job_file(JOBS[0])
    # a plan whose A axis position is far beyond its soft limit after t = 0.5 s
    real = plan.sample

    def sample(t):
        q, qd, qdd = real(t)
        q = np.array(q, copy=True)
        q[..., 0] = np.where(np.asarray(t) > 0.5, 1e3, q[..., 0])
        return q, qd, qdd

    plan.sample = sample   # type: ignore[method-assign]
    n = main.end_tick // main.period_ticks + 1
    assert main.setpoints(n) is None
    assert not main.tripped and main._last_tick is None
    # step() trips at the first period whose END (t_k + 16 ms) is past 0.5 s: 0.5 / 0.016 = 31.25
    tripped_at = next(k for k in range(n) if (main.step(k * 80), main.tripped)[1])
    assert tripped_at == 31
