"""Where each tick's wall time goes in a node (``scripts/bench --profile``): off unless asked for.

Enabled by the environment variable ``SCARA_TICK_STATS`` = a directory (``run_ros(...,
tick_stats=True)`` sets it to ``out_dir/tickstats``); unset or empty: :func:`attach` returns
None and nothing is wrapped. When enabled, :func:`attach` wraps (no node code changes):

- the loop's rcl wait set: time blocked in ``rcl_wait`` (``wait``); everything else in the
  loop (``get_ready_entities``, ``take_message`` incl. rclpy's deserialisation) is ``take``;
- each subscription callback: ``glue`` (lockstep, node logic) for a node, ``write`` for the
  recorder's raw subscriptions (bag write, progress checkpoints);
- ``scara_common.msgfields.decode_*`` (``decode``), ``wire.encode_*`` (``encode``), the core's
  ``sense`` / ``advance`` / ``step`` / ``joint_state`` / ``status`` (``core``),
  ``scara_ros.rclpy_msgs.*_from_cdr`` (``decode``), ``node_base.to_cdr`` / ``to_msg`` (``convert``:
  wire fields -> CDR bytes / rclpy message) and the rest of
  ``ScaraNode.send`` (``publish``: rcl serialisation + DDS write).

Phases are exclusive (a nested call's time is charged to the inner phase), measured with
``time.perf_counter_ns`` (CLOCK_MONOTONIC, system-wide on Linux, so timestamps of different
processes compare). A node's tick closes when it publishes its primary output (plant:
``/scara/sensors``, servo: ``/scara/pwm``, axis: ``/scara/speed_command``, main:
``/scara/position_setpoint``) or, for the recorder, when a ``/scara/sensors`` message is
written: per closed tick one int64 per phase goes into an ``array`` (no logging per tick).
Control-path timestamps (ns) are kept per topic: ``pub`` (publish start) and ``arr`` (the
wake of the ``rcl_wait`` that delivered the message), keyed by tick, for hop latencies.

:meth:`TickStats.dump` (called by ``run_node`` at shutdown) writes ``<dir>/<node>.json``:
``{node, ticks, phases, total_ns, per_tick: {phase: {mean_us, p50_us, p90_us, p99_us}},
cpu_s, ctx_switches, span_ns, pub: {topic: [[tick, ns], ...]}, arr: {...}}``.
Overhead: two ``perf_counter_ns`` calls and one Python frame per wrapped call, ~0.3 us.
"""

from __future__ import annotations

import json
import os
import resource
import time
from array import array
from collections.abc import Callable
from pathlib import Path
from typing import Any

from scara_common import records as c
from scara_common.timebase import TICK_NS

__all__ = ["ENV", "PHASES", "TickStats", "attach", "load_dir", "percentile"]

ENV = "SCARA_TICK_STATS"
PHASES = ("wait", "take", "decode", "glue", "core", "encode", "convert", "publish", "write")
_I = {p: i for i, p in enumerate(PHASES)}
PRIMARY = {"scara_plant": c.TOPIC_SENSORS, "scara_servo": c.TOPIC_PWM, "scara_axis": c.TOPIC_SPEED_COMMAND,
           "scara_main": c.TOPIC_SETPOINT, "scara_recorder": c.TOPIC_SENSORS}
TIMED_TOPICS = (c.TOPIC_SENSORS, c.TOPIC_PWM, c.TOPIC_SPEED_COMMAND, c.TOPIC_SETPOINT, c.TOPIC_PAYLOAD)
_DECODED = {"decode_sensors": c.TOPIC_SENSORS, "decode_pwm": c.TOPIC_PWM,
            "decode_speed_command": c.TOPIC_SPEED_COMMAND, "decode_setpoint": c.TOPIC_SETPOINT,
            "decode_payload": c.TOPIC_PAYLOAD}
CORE_METHODS = ("sense", "advance", "step", "joint_state", "status")
_ns = time.perf_counter_ns


def percentile(sorted_values: list[int], q: float) -> float:
    """Nearest-rank percentile of an ascending list (q in [0, 1]); NaN when empty."""
    if not sorted_values:
        return float("nan")
    return float(sorted_values[min(len(sorted_values) - 1, round(q * (len(sorted_values) - 1)))])


class TickStats:
    """Exclusive per-phase wall-time accumulators of one process, closed per tick."""

    def __init__(self, node: str, out_dir: Path, primary: str | None) -> None:
        self.node = node
        self.out_dir = out_dir
        self.primary = primary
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

    def wrap(self, fn: Callable[..., Any], phase: str) -> Callable[..., Any]:
        """``fn`` with its time charged to ``phase``."""
        p, sw = _I[phase], self.switch

        def timed(*a: Any, **k: Any) -> Any:
            old = sw(p)
            try:
                return fn(*a, **k)
            finally:
                sw(old)

        timed.__wrapped__ = fn  # type: ignore[attr-defined]
        return timed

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


class _TimedWaitSet:
    """The loop's rcl wait set with ``wait`` charged to the wait phase (everything else delegated)."""

    def __init__(self, ws: Any, st: TickStats) -> None:
        self._ws, self._st = ws, st

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ws, name)

    def wait(self, timeout_ns: int) -> Any:
        st = self._st
        st.switch(_I["wait"])
        try:
            return self._ws.wait(timeout_ns)
        finally:
            st.switch(_I["take"])
            st.t_wake = st.t


def _timed_callback(st: TickStats, cb: Callable[[Any], None], phase: str, close: bool) -> Callable[[Any], None]:
    p, take, sw = _I[phase], _I["take"], st.switch

    def timed(msg: Any) -> None:
        sw(p)
        try:
            cb(msg)
        finally:
            if close:
                st.close_tick()
            sw(take)

    return timed


def attach(node: Any, loop: Any, env: dict[str, str] | None = None) -> TickStats | None:
    """Instrument ``node`` served by ``loop`` (a ``WaitSetLoop``) if ``SCARA_TICK_STATS`` is set; else None."""
    out = (os.environ if env is None else env).get(ENV, "")
    if not out:
        return None
    from scara_common import msgfields as wire

    from scara_ros import node_base

    name = node.get_name()
    st = TickStats(name, Path(out), PRIMARY.get(name))
    loop._ws = _TimedWaitSet(loop._ws, st)
    recorder = name == "scara_recorder"
    for sub in loop._subs:
        close = recorder and sub.topic_name == st.primary
        sub.callback = _timed_callback(st, sub.callback, "write" if recorder else "glue", close)
    for fname in dir(wire):
        fn = getattr(wire, fname)
        if not callable(fn) or getattr(fn, "__wrapped__", None) is not None:
            continue
        if fname.startswith("encode_"):
            setattr(wire, fname, st.wrap(fn, "encode"))
        elif fname.startswith("decode_"):
            setattr(wire, fname, _timed_decode(st, fn, _DECODED.get(fname)))
    node_base.to_msg = st.wrap(node_base.to_msg, "convert")
    node_base.to_cdr = st.wrap(node_base.to_cdr, "convert")
    from scara_ros import rclpy_msgs as convert

    convert.pwm_from_cdr = _timed_decode(st, convert.pwm_from_cdr, c.TOPIC_PWM)
    convert.sensors_from_cdr = _timed_decode(st, convert.sensors_from_cdr, c.TOPIC_SENSORS)
    core = getattr(node, "core", None)
    for m in CORE_METHODS:
        fn = getattr(core, m, None)
        if core is not None and callable(fn):
            setattr(core, m, st.wrap(fn, "core"))
    send = getattr(node, "send", None)
    if send is not None:
        node.send = _timed_send(st, send)
    return st


def _timed_decode(st: TickStats, fn: Callable[..., Any], topic: str | None) -> Callable[..., Any]:
    p, sw = _I["decode"], st.switch
    arr = st.arr.get(topic) if topic else None

    def timed(*a: Any, **k: Any) -> Any:
        old = sw(p)
        try:
            rec = fn(*a, **k)
        finally:
            sw(old)
        if arr is not None:
            arr.append(rec[0] if isinstance(rec, tuple) and rec.__class__ is tuple else rec.tick)
            arr.append(st.t_wake)
        return rec

    timed.__wrapped__ = fn  # type: ignore[attr-defined]
    return timed


def _timed_send(st: TickStats, send: Callable[[Any], None]) -> Callable[[Any], None]:
    p, sw = _I["publish"], st.switch

    def timed(w: Any) -> None:
        old = sw(p)
        t0 = st.t     # publish start: readers may wake before publish() returns
        try:
            send(w)
        finally:
            sw(old)
        a = st.pub.get(w.topic)
        if a is not None:
            a.append(w.stamp_ns // TICK_NS)
            a.append(t0)
        if w.topic == st.primary:
            st.close_tick()

    return timed


def load_dir(path: str | Path) -> dict[str, dict[str, Any]]:
    """node name -> dumped summary of every ``*.json`` in a tick-stats directory."""
    out = {}
    for f in sorted(Path(path).glob("*.json")):
        d = json.loads(f.read_text())
        out[d["node"]] = d
    return out
