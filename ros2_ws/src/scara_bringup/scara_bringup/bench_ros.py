"""The ROS measurements of ``scripts/bench``: scara_design.bench (ROS-free) runs this as a process.

    python -m scara_bringup.bench_ros graph --job JOB --out DIR --result FILE [--stop-tick N] [--tick-stats]
        [--compose NODES]... [--link-delay BLOCK.INPUT=TICKS]... [--realtime-rtf R] [--rt-priority P]
    python -m scara_bringup.bench_ros hop --n N --result FILE

``graph``: one :func:`scara_bringup.launcher.run_ros` run of JOB (switched PWM, no summary) into DIR
while the peak RSS (VmHWM, MB) of the launcher's child processes is polled every 0.2 s; writes
``{returncode, message, wall_time_s, end_tick, ticking_wall_s, cpu_s, rss_mb: {node: MB}, realtime}`` and, with
``--tick-stats``, ``tickstats`` (every process's :mod:`scara_ros.tickstats` summary, by node).
``hop``: :func:`scara_ros.bench_hop.round_trips` (WaitSetLoop, CONTROL QoS, 3 extra idle subscribers,
the readers of /scara/sensors) on a domain of its own (:class:`~scara_bringup.launcher.DomainLock`);
writes ``{rtt_us: [...]}``. Exit 0 when the result file is written.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import threading
from pathlib import Path
from typing import Any

from scara_ros import bench_hop, tickstats

from scara_bringup.compose import parse_group
from scara_bringup.launcher import MODULES, DomainLock, ros_env, run_ros

__all__ = ["RssWatch", "graph_run", "hop_round_trips", "main"]

#: extra idle subscribers of the hop measurement: the recorder, axis and main read /scara/sensors too
HOP_EXTRA_SUBSCRIBERS = 3
#: module -> process name (the recorder, a node started alone by its module)
NAMES = {mod: name for name, mod in MODULES.items()}


def process_name(argv: list[str]) -> str:
    """A node process's name from its command line: the group a ``scara_bringup.compose`` process
    hosts ("servo+plant"; one node: its name), the recorder, a node started by its module; "" for
    anything else (the lifecycle bring-up client)."""
    if "-m" not in argv[:-1]:
        return ""
    i = argv.index("-m") + 1
    if argv[i] != "scara_bringup.compose":
        return NAMES.get(argv[i], "")    # a node or the recorder; not the bring-up client or a helper
    return "+".join(a for a in itertools.takewhile(lambda a: a != "--ros-args", argv[i + 1:])
                    if a and not a.startswith("-"))


class RssWatch:
    """Poll VmHWM of this process's child processes (the launcher's nodes) by module name."""

    def __init__(self, period_s: float = 0.2) -> None:
        self.peak: dict[str, float] = {}
        self._stop = threading.Event()
        self._period = period_s
        self._t = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> RssWatch:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join()

    def _loop(self) -> None:
        me = str(os.getpid())
        while not self._stop.is_set():
            for d in Path("/proc").iterdir():
                if not d.name.isdigit():
                    continue
                try:
                    status = (d / "status").read_text()
                    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
                    if fields.get("PPid", "").strip() != me:
                        continue
                    argv = (d / "cmdline").read_bytes().split(b"\0")
                    name = process_name([a.decode() for a in argv])
                    hwm = float(fields.get("VmHWM", "0 kB").split()[0]) / 1024.0
                except (OSError, ValueError):
                    continue
                if name:
                    self.peak[name] = max(self.peak.get(name, 0.0), hwm)
            self._stop.wait(self._period)


def graph_run(job: Path, out: Path, stop_tick: int | None, tick_stats: bool = False,
              compose: list[tuple[str, ...]] | None = None, delays: dict[str, int] | None = None,
              rtf: float | None = None, rt_priority: int = 0) -> dict[str, Any]:
    """One ROS graph run of ``job`` (switched PWM; ``compose``: groups of nodes sharing a process;
    ``delays``: link delays; ``rtf``: real time at that factor, None: lockstep; ``rt_priority``: its
    SCHED_FIFO priority) and the peak RSS of its processes."""
    rt = {} if rtf is None else {"realtime": True, "rtf": rtf, "realtime_priority": rt_priority}
    with RssWatch() as watch:
        r = run_ros(job, None, out, "switched", progress=False, stop_tick=stop_tick, summarize=False,
                    tick_stats=tick_stats, compose=compose or (), delays=delays, **rt)
    res: dict[str, Any] = {
        "returncode": r.returncode, "message": r.message, "wall_time_s": r.wall_time_s, "end_tick": r.end_tick,
        "ticking_wall_s": r.ticking_wall_s if math.isfinite(r.ticking_wall_s) else None, "cpu_s": r.cpu_s,
        "ticking_cpu_s": r.ticking_cpu_s, "rss_mb": {k: round(v, 1) for k, v in watch.peak.items()},
        "realtime": r.realtime,
    }
    if tick_stats:
        res["tickstats"] = tickstats.load_dir(out / "tickstats")
    return res


def hop_round_trips(n: int) -> list[float]:
    """:func:`scara_ros.bench_hop.round_trips` (waitset) on a locked domain, localhost discovery."""
    lock = DomainLock()
    try:
        os.environ.update(ros_env(lock.id))
        return bench_hop.round_trips("waitset", n, HOP_EXTRA_SUBSCRIBERS)
    finally:
        lock.release()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_bringup.bench_ros", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    g = sub.add_parser("graph", help="one ROS graph run")
    g.add_argument("--job", required=True, type=Path)
    g.add_argument("--out", required=True, type=Path)
    g.add_argument("--stop-tick", type=int, default=None)
    g.add_argument("--tick-stats", action="store_true")
    g.add_argument("--compose", action="append", default=[], type=parse_group, metavar="NODES",
                   help="nodes sharing a process (servo+plant); repeatable")
    g.add_argument("--link-delay", action="append", default=[], metavar="BLOCK.INPUT=TICKS")
    g.add_argument("--realtime-rtf", type=float, default=None, metavar="R", help="real time at this factor")
    g.add_argument("--rt-priority", type=int, default=0, metavar="P", help="real time: SCHED_FIFO priority")
    h = sub.add_parser("hop", help="hop latency between two processes")
    h.add_argument("--n", type=int, required=True)
    for p in (g, h):
        p.add_argument("--result", required=True, type=Path, help="JSON result file")
    a = ap.parse_args(argv)
    if a.what == "graph":
        delays = {k: int(v) for k, _, v in (d.partition("=") for d in a.link_delay)}
        res = graph_run(a.job, a.out, a.stop_tick, a.tick_stats, a.compose, delays, a.realtime_rtf, a.rt_priority)
    else:
        res = {"rtt_us": hop_round_trips(a.n)}
    a.result.write_text(json.dumps(res) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
