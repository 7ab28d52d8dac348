"""Where each tick's wall time goes in a process (``scripts/bench --profile``): off unless asked for.

Enabled by the environment variable ``SCARA_TICK_STATS`` = a directory (``run_ros(...,
tick_stats=True)`` sets it to ``out_dir/tickstats``); unset or empty: :func:`enabled` returns
None and the hosts run without it. When enabled, the hosts charge their time to the phases
through explicit hooks (:meth:`TickStats.switch`):

- ``wait``: blocked in ``rcl_wait`` (scara_ros.node_base.WaitSetLoop); ``take``: the rest of the
  loop (``get_ready_entities``, ``take_message``);
- ``decode``: CDR -> the input value (scara_ros.rclpy_msgs parsers); ``step``: the runner with the
  block kernels and the message layer (scara_common.composition, scara_common.msgfields);
- ``convert``: message fields -> CDR bytes; ``publish``: rcl serialisation + DDS write;
- ``write``: the recorder's bag writes.

Phases are exclusive, measured with ``time.perf_counter_ns`` (CLOCK_MONOTONIC, system-wide on
Linux, so timestamps of different processes compare). A host's tick closes when its runner
completes a tick; the recorder's when it writes a ``/scara/sensors`` message: per closed tick one
int64 per phase goes into an ``array``. Control-path timestamps (ns) are kept per topic: ``pub``
(publish start) and ``arr`` (the wake of the ``rcl_wait`` that delivered the message), keyed by
tick, for hop latencies. :meth:`TickStats.dump` (at shutdown) writes ``<dir>/<process>.json``:
``{node, ticks, phases, total_ns, per_tick: {phase: {mean_us, p50_us, p90_us, p99_us}}, cpu_s,
ctx_switches, span_ns, pub: {topic: [[tick, ns], ...]}, arr: {...}}``.
"""

from __future__ import annotations

import cProfile
import json
import os
import resource
import time
from array import array
from pathlib import Path
from typing import Any

from scara_common import records as c
from scara_common.timebase import TICK_NS

__all__ = ["ENV", "PHASES", "PHASE", "TickStats", "enabled", "load_dir", "percentile"]

ENV = "SCARA_TICK_STATS"
PHASES = ("wait", "take", "decode", "step", "convert", "publish", "write")
PHASE = {p: i for i, p in enumerate(PHASES)}
_I = PHASE
TIMED_TOPICS = (c.TOPIC_SENSORS, c.TOPIC_ENCODER, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT, c.TOPIC_PAYLOAD)
_ns = time.perf_counter_ns


def enabled(name: str, env: dict[str, str] | None = None) -> TickStats | None:
    """A :class:`TickStats` for process ``name`` if ``SCARA_TICK_STATS`` is set, else None."""
    out = (os.environ if env is None else env).get(ENV, "")
    return TickStats(name, Path(out)) if out else None


#: environment variable: a directory for a cProfile dump of every node process (``<process>.prof``)
CPROFILE_ENV = "SCARA_CPROFILE"


def profiler(env: dict[str, str] | None = None) -> cProfile.Profile | None:
    """A started :class:`cProfile.Profile` if ``SCARA_CPROFILE`` names a directory, else None
    (:func:`scara_ros.host.run_nodes` dumps it with :func:`dump_profile` at exit)."""
    if not (os.environ if env is None else env).get(CPROFILE_ENV):
        return None
    prof = cProfile.Profile()
    prof.enable()
    return prof


def dump_profile(prof: cProfile.Profile, name: str) -> Path:
    """Stop ``prof`` and write it to ``$SCARA_CPROFILE/<name>.prof`` (read with :mod:`pstats`)."""
    prof.disable()
    out = Path(os.environ[CPROFILE_ENV])
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.prof"
    prof.dump_stats(path)
    return path


def percentile(sorted_values: list[int], q: float) -> float:
    """Nearest-rank percentile of an ascending list (q in [0, 1]); NaN when empty."""
    if not sorted_values:
        return float("nan")
    return float(sorted_values[min(len(sorted_values) - 1, round(q * (len(sorted_values) - 1)))])


class TickStats:
    """Exclusive per-phase wall-time accumulators of one process, closed per tick."""

    def __init__(self, node: str, out_dir: Path) -> None:
        self.node = node
        self.out_dir = out_dir
        self._ticks_done = 0
        self.acc = [0] * len(PHASES)
        self._mark = [0] * len(PHASES)
        self.ticks = [array("q") for _ in PHASES]
        self.cur = _I["take"]
        self.t = _ns()
        self.t_wake = self.t
        self.t_first: int | None = None
        self.t_last = self.t
        self.pub: dict[str, array] = {t: array("q") for t in TIMED_TOPICS}
        self.arr: dict[str, array] = {t: array("q") for t in TIMED_TOPICS}
        self._ru0 = resource.getrusage(resource.RUSAGE_SELF)

    def switch(self, phase: int) -> int:
        """Charge the time since the last switch to the current phase; enter ``phase``; return the old one."""
        now = _ns()
        self.acc[self.cur] += now - self.t
        self.t = now
        old, self.cur = self.cur, phase
        return old

    def close_tick(self) -> None:
        """End the current tick: store each phase's time since the previous close."""
        self.switch(self.cur)
        acc, mark, ticks = self.acc, self._mark, self.ticks
        for i in range(len(acc)):
            ticks[i].append(acc[i] - mark[i])
            mark[i] = acc[i]
        self.t_last = self.t
        if self.t_first is None:
            self.t_first = self.t

    def close_ticks(self, tick: int) -> None:
        """The host's runner is at ``tick``: close one tick per tick completed since the last call."""
        if tick > self._ticks_done:
            self.close_tick()
            self._ticks_done = tick

    def published(self, topic: str, stamp_ns: int, t0: int) -> None:
        """A control-path message of ``stamp_ns`` was published, starting at ``t0`` (ns)."""
        a = self.pub.get(topic)
        if a is not None:
            a.append(stamp_ns // TICK_NS)
            a.append(t0)

    def arrived(self, topic: str, tick: int) -> None:
        """A control-path message of ``tick`` arrived with the last wake of the loop."""
        a = self.arr.get(topic)
        if a is not None:
            a.append(tick)
            a.append(self.t_wake)

    def woke(self) -> None:
        """The loop's ``rcl_wait`` returned: the wait ends, the take begins."""
        self.switch(_I["take"])
        self.t_wake = self.t

    def summary(self) -> dict[str, Any]:
        self.switch(self.cur)
        ru = resource.getrusage(resource.RUSAGE_SELF)
        per_tick = {}
        for p, a in zip(PHASES, self.ticks, strict=True):
            s = sorted(a)
            n = len(s)
            per_tick[p] = {"mean_us": sum(s) / n / 1e3 if n else float("nan"), "p50_us": percentile(s, 0.5) / 1e3,
                           "p90_us": percentile(s, 0.9) / 1e3, "p99_us": percentile(s, 0.99) / 1e3}
        return {
            "node": self.node, "ticks": len(self.ticks[0]), "phases": list(PHASES),
            "total_ns": dict(zip(PHASES, self.acc, strict=True)),
            "ticked_ns": {p: sum(a) for p, a in zip(PHASES, self.ticks, strict=True)},
            "per_tick": per_tick,
            "span_ns": (self.t_last - self.t_first) if self.t_first is not None else 0,
            "cpu_s": {"user": ru.ru_utime - self._ru0.ru_utime, "system": ru.ru_stime - self._ru0.ru_stime},
            "ctx_switches": {"voluntary": ru.ru_nvcsw - self._ru0.ru_nvcsw,
                             "involuntary": ru.ru_nivcsw - self._ru0.ru_nivcsw},
            "pub": {t: [[a[i], a[i + 1]] for i in range(0, len(a), 2)] for t, a in self.pub.items() if a},
            "arr": {t: [[a[i], a[i + 1]] for i in range(0, len(a), 2)] for t, a in self.arr.items() if a},
        }

    def dump(self) -> Path:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        path = self.out_dir / f"{self.node}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.summary()))
        os.replace(tmp, path)
        return path


def load_dir(path: str | Path) -> dict[str, dict[str, Any]]:
    """node name -> dumped summary of every ``*.json`` in a tick-stats directory."""
    out = {}
    for f in sorted(Path(path).glob("*.json")):
        d = json.loads(f.read_text())
        out[d["node"]] = d
    return out
