"""Deadline accounting of a real-time run (docs/ros.md, "Real time"). ROS-free, stdlib only.

In real time the time master (the process hosting the plant, or an external driver) runs tick k
at wall time ``t0 + k * 0.2 ms / R`` (:class:`WallClock`) and never waits; the other blocks act when
their trigger input (the measurement: sensors, encoder) arrives. A command input (PWM, speed
command, setpoint, payload) whose sample is not there when the tick that needs it runs is a
**miss**: the receiver holds the last value (scara_engine.compiled_loop.run) and counts it here.

Per link (:class:`LinkStats`): ``due`` (samples that had to take effect), ``misses``, the worst
lateness (arrival after the tick that needed it, for a missed sample that came later), and the
slack of every sample in time (the tick's execution minus the arrival), kept for percentiles and a
histogram. ``consecutive``: misses in a row, which a node's miss budget turns into a protection
fault. Times are ``time.monotonic`` seconds (CLOCK_MONOTONIC, shared by the processes).
"""

from __future__ import annotations

import bisect
import math
from array import array
from typing import Any

__all__ = ["LinkStats", "DeadlineBook", "WallClock", "SLACK_EDGES_US", "percentile"]

#: slack histogram bin edges (us): a negative slack never occurs (a sample in time has slack >= 0)
SLACK_EDGES_US = (0, 25, 50, 100, 200, 400, 800, 1600, 3200, 6400, 12800)


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile of ascending ``values`` (q in [0, 1]); nan when empty."""
    if not values:
        return math.nan
    return values[min(len(values) - 1, round(q * (len(values) - 1)))]


class LinkStats:
    """Deadline statistics of one command link (the receiving block's input ``name``)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.due = 0
        self.misses = 0
        self.late_arrivals = 0             # missed samples that arrived later
        self.worst_lateness_s = 0.0
        self.consecutive = 0
        self.max_consecutive = 0
        self.slack_s = array("d")
        self.hist = [0] * (len(SLACK_EDGES_US) + 1)   # bin j: [edge j-1, edge j); last: >= the last edge

    def hit(self, slack_s: float) -> None:
        self.due += 1
        self.consecutive = 0
        self.slack_s.append(slack_s)
        self.hist[bisect.bisect_right(SLACK_EDGES_US, slack_s * 1e6)] += 1

    def miss(self) -> int:
        """A miss; the number of misses in a row."""
        self.due += 1
        self.misses += 1
        self.consecutive += 1
        self.max_consecutive = max(self.max_consecutive, self.consecutive)
        return self.consecutive

    def late(self, lateness_s: float) -> None:
        self.late_arrivals += 1
        self.worst_lateness_s = max(self.worst_lateness_s, lateness_s)

    def status(self) -> dict[str, str]:
        """/diagnostics values (``rt.<name>.*``): counts, worst lateness, slack median from the histogram."""
        p = f"rt.{self.name}."
        return {p + "due": str(self.due), p + "misses": str(self.misses),
                p + "worst_lateness_us": f"{self.worst_lateness_s * 1e6:.0f}",
                p + "max_consecutive_misses": str(self.max_consecutive)}

    def summary(self) -> dict[str, Any]:
        """The link's record in summary.json (exact slack percentiles, the histogram)."""
        slack = sorted(self.slack_s)
        us = [round(percentile(slack, q) * 1e6, 1) if slack else None for q in (0.001, 0.01, 0.5, 0.99)]
        return {"due": self.due, "misses": self.misses, "miss_ratio": self.misses / self.due if self.due else 0.0,
                "late_arrivals": self.late_arrivals, "worst_lateness_us": round(self.worst_lateness_s * 1e6, 1),
                "max_consecutive_misses": self.max_consecutive,
                "slack_us": {"p0.1": us[0], "p1": us[1], "p50": us[2], "p99": us[3]},
                "slack_hist": {"edges_us": list(SLACK_EDGES_US), "counts": list(self.hist)}}


class DeadlineBook:
    """The links of one process: arrival times, misses waiting for their late sample, statistics."""

    def __init__(self, names: list[str]) -> None:
        self.links = {n: LinkStats(n) for n in names}
        self._arrived: dict[str, dict[int, float]] = {n: {} for n in names}
        self._missed: dict[str, dict[int, float]] = {n: {} for n in names}

    def arrived(self, name: str, stamp: int, t: float) -> None:
        """Sample ``stamp`` of input ``name`` arrived at ``t``."""
        t_exec = self._missed[name].pop(stamp, None)
        if t_exec is not None:           # it was needed before: late
            self.links[name].late(t - t_exec)
        else:
            self._arrived[name][stamp] = t

    def used(self, name: str, stamp: int, hit: bool, t_exec: float) -> int:
        """The tick that needed ``stamp`` ran at ``t_exec`` with it (``hit``) or without; returns the
        misses in a row on the link."""
        link = self.links[name]
        arrived = self._arrived[name]
        if hit:
            t = arrived.pop(stamp, t_exec)
            link.hit(max(0.0, t_exec - t))
            n = 0
        else:
            self._missed[name][stamp] = t_exec
            n = link.miss()
        for old in [s for s in arrived if s < stamp]:   # samples nobody will use any more
            del arrived[old]
        missed = self._missed[name]
        if len(missed) > 4096:           # never-arriving samples: forget the oldest
            for old in sorted(missed)[:len(missed) - 4096]:
                del missed[old]
        return n

    def status(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for link in self.links.values():
            out.update(link.status())
        return out

    def summary(self) -> dict[str, Any]:
        return {n: link.summary() for n, link in self.links.items()}


class WallClock:
    """The time master's schedule: tick k is due at ``t0 + k * tick_s / rtf`` (monotonic s).

    The ticks run in groups of ``grain`` that end on multiples of it (tick 0 alone): a group runs
    when its last tick is due, so the master wakes once a group, not once a tick. With ``grain`` no
    larger than the delay of any remote command it reads, every command still has its full slack
    (docs/ros.md "Real time"): the measurements of a group go out when its last tick is due, and the
    command they lead to is first needed by a group that runs ``grain`` ticks later or more.
    :meth:`until` says which ticks may run now; :meth:`ran` records that ticks [first, last) ran at
    ``now``: one that ran more than one period after its group was due is an overrun (the master
    fell behind its own clock; it catches up, never stretches time).
    """

    def __init__(self, t0: float, tick_s: float, rtf: float, grain: int = 1) -> None:
        if not (math.isfinite(rtf) and rtf > 0):
            raise ValueError(f"rtf must be a finite number > 0, got {rtf}")
        if grain < 1:
            raise ValueError(f"grain must be >= 1 tick, got {grain}")
        self.t0 = t0
        self.tick_s = tick_s
        self.rtf = rtf
        self.grain = int(grain)
        self.period_s = tick_s / rtf
        self.overruns = 0
        self.worst_overrun_s = 0.0
        self.first: tuple[int, float] | None = None   # (tick, wall) of the first tick run
        self.last: tuple[int, float] | None = None    # (tick of the last tick run, wall)

    def due(self, k: int) -> float:
        return self.t0 + k * self.period_s

    def group_end(self, k: int) -> int:
        """The last tick of the group of tick ``k`` (the multiple of ``grain`` at or above it)."""
        return -(-k // self.grain) * self.grain

    def wake(self, k: int) -> float:
        """When the group of tick ``k`` is due (monotonic s)."""
        return self.due(self.group_end(k))

    def until(self, now: float) -> int:
        """The first tick whose group is not yet due at ``now`` (ticks below it may run)."""
        last_due = math.floor((now - self.t0) / self.period_s)
        return max(0, last_due // self.grain * self.grain + 1)

    def ran(self, first: int, last: int, now: float) -> None:
        if last <= first:
            return
        if self.first is None:
            self.first = (first, now)
        self.last = (last - 1, now)
        behind = now - self.wake(first)
        if behind > self.period_s:
            # ticks k in [first, last) whose group was due more than one period before now
            newest = math.ceil((now - self.t0) / self.period_s - 1.0) - 1   # the last group end overrun
            n = min(last, newest // self.grain * self.grain + 1) - first
            self.overruns += max(1, n)
            self.worst_overrun_s = max(self.worst_overrun_s, behind - self.period_s)

    @property
    def rtf_achieved(self) -> float | None:
        if self.first is None or self.last is None or self.last[1] <= self.first[1]:
            return None
        return (self.last[0] - self.first[0]) * self.tick_s / (self.last[1] - self.first[1])

    def status(self) -> dict[str, str]:
        return {"rt.overruns": str(self.overruns), "rt.worst_overrun_us": f"{self.worst_overrun_s * 1e6:.0f}"}

    def summary(self) -> dict[str, Any]:
        """Overruns, the requested and the achieved RTF (first to last tick run)."""
        a = self.rtf_achieved
        return {"overruns": self.overruns, "worst_overrun_us": round(self.worst_overrun_s * 1e6, 1),
                "rtf_requested": self.rtf, "rtf_achieved": None if a is None else round(a, 5)}
