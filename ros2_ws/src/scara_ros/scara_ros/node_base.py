"""The executor loop shared by the SCARA processes: one rcl wait set for every node of a process.

Transport choice (measured, docs/ros.md): one rcl wait set per process holding every subscription
of its nodes plus the SIGINT guard condition. The loop blocks in ``rcl_wait`` (no busy polling, no
wall-clock timer; a watchdog deadline only bounds the wait), then takes every ready message with
``take_message`` and calls the subscription's callback. The default executor adds 150-400 us per
hop (task machinery); ``EventsExecutor().spin()`` hangs in this build.

Nodes served by this loop must not rely on timers (``start_parameter_services`` is off): everything
is driven by incoming messages. Their services (the lifecycle services of a managed node, its
``~/reset_fault``) are served in the loop's thread, between two waits, but they are not in its wait
set: a :class:`_ServiceWaker` thread waits on them in a wait set of its own and, when a request is
in, wakes the loop through the guard condition it waits on anyway (the SIGINT one): a wait set's
cost grows with every entity added before each wait (about 0.4 us a guard condition, 1.2 us a
service, measured), the per-tick path keeps its subscriptions and one guard condition.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition

__all__ = ["WaitSetLoop"]


class _ServiceWaker:
    """A thread that waits for requests on ``services`` (their own wait set) and wakes the loop.

    When a request is in: ``pending`` is set, the loop's guard condition ``wake`` is triggered, and
    the thread waits until the loop has taken every request (:meth:`served`) before it waits again
    (the requests stay in their queues until then, so it would not block).
    """

    #: bound on one wait (ns): the thread sees a shut-down context (SIGINT) or ``close`` within it
    POLL_NS = 200_000_000

    def __init__(self, ctx: Any, services: Sequence[Any], wake: Any) -> None:
        self._ctx, self._services, self._wake = ctx, list(services), wake
        self._stop = _rclpy.GuardCondition(ctx.handle)
        self._ws = _rclpy.WaitSet(0, 1, 0, 0, len(self._services), 0, ctx.handle)
        self._taken = threading.Event()
        self._closing = False
        self.pending = False
        self._thread = threading.Thread(target=self._run, name="service-waker", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        ws = self._ws
        while not self._closing:
            ws.clear_entities()
            for s in self._services:
                ws.add_service(s.handle)
            ws.add_guard_condition(self._stop)
            ws.wait(self.POLL_NS)   # the GIL is released while rcl waits
            if self._closing or not self._ctx.ok():
                return
            if ws.get_ready_entities("service"):
                self._taken.clear()
                self.pending = True
                self._wake.trigger_guard_condition()
                while not self._taken.wait(0.5):
                    if self._closing:
                        return

    def served(self) -> None:
        self.pending = False
        self._taken.set()

    def close(self) -> None:
        self._closing = True
        self._taken.set()
        try:
            self._stop.trigger_guard_condition()
        except Exception:  # noqa: BLE001 - the context may be shut down: the thread's wait is bounded anyway
            pass
        self._thread.join(1.0)
        if not self._thread.is_alive():   # rcl objects freed here, not by the interpreter's last collection
            self._ws.destroy_when_not_in_use()
            self._stop.destroy_when_not_in_use()


class WaitSetLoop:
    """Serve the subscriptions of ``nodes`` (one context) from one rcl wait set, in the calling thread.

    ``spin(target, done)`` returns when ``done()`` is true after a dispatch, or raises
    ``ExternalShutdownException`` when the context is shut down (SIGINT/SIGTERM). Messages of one
    ready subscription are drained in arrival order before the next. ``stats``: a
    scara_ros.tickstats.TickStats charged with the wait (None: not measured). The nodes' services
    are served too (module docstring); a node that creates subscriptions later (a managed node's
    configure) calls :meth:`refresh`.
    """

    def __init__(self, nodes: Node | Sequence[Node], *, wake_period_s: float = 1.0, stats: Any = None) -> None:
        nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
        self._nodes = nodes
        self._ctx = nodes[0].context
        self._gc = SignalHandlerGuardCondition(context=self._ctx)
        self._timeout_ns = int(wake_period_s * 1e9)
        self._services = [s for n in nodes for s in n.services]
        self._waker = _ServiceWaker(self._ctx, self._services, self._gc.handle) if self._services else None
        self._stats = stats
        self.refresh()

    def refresh(self) -> None:
        """Take the nodes' current subscriptions (created or destroyed since)."""
        self._subs = [s for n in self._nodes for s in n.subscriptions]
        if getattr(self, "_ws", None) is not None:
            self._ws.destroy_when_not_in_use()
        self._ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._ctx.handle)
        self._by_ptr = {s.handle.pointer: s for s in self._subs}

    def _serve(self) -> int:
        """Take and answer every pending request of the nodes' services (in this thread)."""
        n = 0
        for srv in self._services:
            while True:
                with srv.handle:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                if header is None:
                    break
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
                n += 1
        self._waker.served()
        return n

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
        if self._waker is not None and self._waker.pending:
            # a request may create or destroy subscriptions (configure, cleanup): their messages
            # are taken after the next wait, which returns at once for them
            return self._serve()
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

        A target off the control path (the recorder) may set ``batch_s``: after a wake that
        dispatched messages the loop sleeps that long, so the next wake takes the messages that came
        meanwhile in one go. Waking costs more than taking (measured, docs/ros.md "Recorder": a
        reader woken per message spends ~45 us of CPU on it, one taking bursts of 8
        ~19 us); nothing waits for such a reader but the publishers' reliable queues.
        """
        idle = getattr(target, "on_idle", None)
        wake = getattr(target, "on_wake", None)
        deadline = getattr(target, "wake_deadline", None)
        batch_s = float(getattr(target, "batch_s", 0.0))
        while not done():
            timeout_ns = None
            if deadline is not None and (d := deadline()) is not None:
                timeout_ns = min(self._timeout_ns, max(0, int((d - time.monotonic()) * 1e9) + 1))
            if not self.spin_once(timeout_ns):
                if idle is not None:
                    idle()
            elif batch_s:
                time.sleep(batch_s)
            if wake is not None:
                wake()

    def destroy(self) -> None:
        if self._waker is not None:
            self._waker.close()
        self._ws.destroy_when_not_in_use()
        self._gc.destroy()
