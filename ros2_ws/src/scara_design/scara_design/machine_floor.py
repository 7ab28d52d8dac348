"""The machine's own real-time floor (``scripts/bench``, docs/performance.md "Real time on this machine").

A bare periodic loop does what the real-time time master does between its ticks and nothing else: it
sleeps until the next 0.2 ms tick is due (scara_ros.deadlines.WallClock) and notes how late it woke.
Whatever this loop misses, no program on the same machine, scheduler and priority can meet: a
period in which the loop woke more than ``slack_s`` late is one in which the master could not have
consumed a command due then. The hypervisor's share is read beside it from ``/proc/stat`` (``steal``:
time the virtual CPUs were runnable but the host ran something else), for the loop and for any run
(:class:`Steal`).

    python -m scara_design.machine_floor [--seconds S] [--priority P] [--slack-ms MS]

prints the :func:`measure` result as JSON. Linux only (``/proc/stat``, ``os.sched_setscheduler``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scara_common.timebase import tick_s

__all__ = ["Steal", "measure", "main"]


def _cpu_jiffies() -> tuple[int, int]:
    """(steal, total) jiffies of all CPUs since boot (/proc/stat, first line)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    # user nice system idle iowait irq softirq steal [guest guest_nice: already counted in user/nice]
    return fields[7], sum(fields[:8])


@dataclass
class Steal:
    """Share of the machine's CPU time the hypervisor took (steal) between :meth:`start` and :meth:`ratio`."""

    steal0: int = 0
    total0: int = 0

    def start(self) -> Steal:
        self.steal0, self.total0 = _cpu_jiffies()
        return self

    def ratio(self) -> float | None:
        """Stolen / all CPU time since :meth:`start` (None when no time passed or /proc/stat lacks it)."""
        s, t = _cpu_jiffies()
        return (s - self.steal0) / (t - self.total0) if t > self.total0 else None


def measure(seconds: float, *, priority: int = 0, slack_s: float = 1.6e-3,
            period_s: float = tick_s(1)) -> dict[str, Any]:
    """Run the bare loop for ``seconds`` at SCHED_FIFO ``priority`` (0: the normal scheduler; refused
    without the privilege: then the normal one, said in ``scheduler``) and return how late it woke:
    ``periods``, ``late_ratio`` (periods woken more than ``slack_s`` after their due time),
    ``late_p50_us``/``late_p99_us``/``late_p999_us``/``worst_late_ms``, ``steal_ratio``."""
    if seconds <= 0 or period_s <= 0 or slack_s < 0:
        raise ValueError(f"seconds and period_s must be > 0 and slack_s >= 0, got {seconds}, {period_s}, {slack_s}")
    scheduler = "normal"
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            scheduler = f"SCHED_FIFO {priority}"
        except (OSError, AttributeError) as exc:
            scheduler = f"normal (SCHED_FIFO {priority} refused: {exc})"
    n = max(1, int(round(seconds / period_s)))
    late = np.empty(n)
    steal = Steal().start()
    t0 = time.monotonic()
    for k in range(n):
        due = t0 + (k + 1) * period_s
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        late[k] = time.monotonic() - due
    ratio = steal.ratio()
    q = np.quantile(late, [0.5, 0.99, 0.999])
    return {"seconds": seconds, "period_us": period_s * 1e6, "slack_us": slack_s * 1e6, "scheduler": scheduler,
            "periods": n, "late_ratio": float(np.mean(late > slack_s)), "late_p50_us": float(q[0] * 1e6),
            "late_p99_us": float(q[1] * 1e6), "late_p999_us": float(q[2] * 1e6),
            "worst_late_ms": float(late.max() * 1e3), "steal_ratio": ratio}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_design.machine_floor", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="how long the loop runs (s, default 10)")
    ap.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority (0: the normal scheduler)")
    ap.add_argument("--slack-ms", type=float, default=1.6, help="a wake-up later than this is a miss (ms)")
    a = ap.parse_args(argv)
    print(json.dumps(measure(a.seconds, priority=a.priority, slack_s=a.slack_ms * 1e-3)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
