"""The executor loop shared by the SCARA processes: one rcl wait set for every node of a process.

Transport choice (measured, docs/ros.md): one rcl wait set per process holding every subscription
of its nodes plus the SIGINT guard condition. The loop blocks in ``rcl_wait`` (no busy polling, no
wall-clock timer; a watchdog deadline only bounds the wait), then takes every ready message with
``take_message`` and calls the subscription's callback. The default executor adds 150-400 us per
hop (task machinery); ``EventsExecutor().spin()`` hangs in this build.

Nodes served by this loop must not rely on timers or services (``start_parameter_services`` is
off): everything is driven by incoming messages.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition

__all__ = ["WaitSetLoop"]


class WaitSetLoop:
    """Serve the subscriptions of ``nodes`` (one context) from one rcl wait set, in the calling thread.

    ``spin(target, done)`` returns when ``done()`` is true after a dispatch, or raises
    ``ExternalShutdownException`` when the context is shut down (SIGINT/SIGTERM). Messages of one
    ready subscription are drained in arrival order before the next. ``stats``: a
    scara_ros.tickstats.TickStats charged with the wait (None: not measured).
    """

    def __init__(self, nodes: Node | Sequence[Node], *, wake_period_s: float = 1.0, stats: Any = None) -> None:
        nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
        self._ctx = nodes[0].context
        self._gc = SignalHandlerGuardCondition(context=self._ctx)
        self._timeout_ns = int(wake_period_s * 1e9)
        self._subs = [s for n in nodes for s in n.subscriptions]
        self._ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._ctx.handle)
        self._by_ptr = {s.handle.pointer: s for s in self._subs}
        self._stats = stats

    def spin_once(self, timeout_ns: int | None = None) -> int:
        """Wait once, dispatch every ready message; return how many were dispatched."""
        ws = self._ws
        ws.clear_entities()
        for s in self._subs:
            ws.add_subscription(s.handle)
        ws.add_guard_condition(self._gc.handle)
        st = self._stats
        if st is not None:
            st.switch(0)   # tickstats.PHASE["wait"]
        ws.wait(self._timeout_ns if timeout_ns is None else timeout_ns)
        if st is not None:
            st.woke()
        if not self._ctx.ok():
            raise ExternalShutdownException()
        n = 0
        for ptr in ws.get_ready_entities("subscription"):
            sub = self._by_ptr[ptr]
            with sub.handle:
                while True:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                    if got is None:
                        break
                    sub.callback(got[0])
                    n += 1
        return n

    def spin(self, target: Any, done: Callable[[], bool] = lambda: False) -> None:
        """Dispatch until ``done()`` or shutdown; ``target.on_idle()`` (if any) after a quiet wake.

        A target with wall-clock watchdogs defines ``wake_deadline() -> float | None`` (monotonic s)
        and ``on_wake()``: the wait is bounded by that deadline (never below 0, never above the
        wake period; no polling) and ``on_wake()`` runs after every wait, quiet or not.
        """
        idle = getattr(target, "on_idle", None)
        wake = getattr(target, "on_wake", None)
        deadline = getattr(target, "wake_deadline", None)
        while not done():
            timeout_ns = None
            if deadline is not None and (d := deadline()) is not None:
                timeout_ns = min(self._timeout_ns, max(0, int((d - time.monotonic()) * 1e9) + 1))
            if not self.spin_once(timeout_ns) and idle is not None:
                idle()
            if wake is not None:
                wake()

    def destroy(self) -> None:
        self._gc.destroy()
