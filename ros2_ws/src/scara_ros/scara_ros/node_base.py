"""Executor loop and process lifecycle shared by the SCARA nodes.

Transport choice (measured, docs/ros.md): one rcl wait set per process holding every
subscription of the node plus the SIGINT guard condition. The loop blocks in
``rcl_wait`` (no busy polling, no wall-clock timer; a node's watchdog deadline only bounds
the wait, ``WaitSetLoop.spin``), then takes every ready message with
``take_message`` and calls the subscription's callback. The default executor adds
150-400 us per hop (task machinery); ``EventsExecutor().spin()`` hangs in this build.

Nodes built on this loop must not rely on timers or services (``start_parameter_services``
is off): everything is driven by incoming messages. The ``/clock`` subscription of the
node's ``TimeSource`` (``use_sim_time``) is an ordinary subscription and is served too.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerGuardCondition
from scara_common import msgfields as wire
from scara_common.records import (
    TOPIC_DIAGNOSTICS,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
    TOPIC_SPEED_COMMAND,
)

from scara_ros import tickstats
from scara_ros.params import ROBOT_FILE, NodeParameterError, Param, declare_params, load_robot_param
from scara_ros.qos import CONTROL, LATCHED
from scara_ros.rclpy_msgs import to_cdr, to_msg, topic_class

__all__ = ["WaitSetLoop", "run_node", "ScaraNode", "CONTRACT_READERS", "RECORDER_NODE"]

#: Subscribers each contract topic has besides the recorder (docs/interfaces.md). A node
#: publishes the first message of a topic only once that many (and, with ``record``, the
#: recorder) are matched, so nothing published at start-up is lost (reliable, volatile).
CONTRACT_READERS = {TOPIC_SENSORS: 3, TOPIC_PWM: 1, TOPIC_PAYLOAD: 1, TOPIC_SPEED_COMMAND: 1, TOPIC_SETPOINT: 1}
RECORDER_NODE = "scara_recorder"
FAULT_ACK_S = 2.0   # bound on the wait for a dying node's last /diagnostics to be acknowledged


class WaitSetLoop:
    """Serve a node's subscriptions from one rcl wait set, in the calling thread.

    ``spin(done)`` returns when ``done()`` is true after a dispatch, or raises
    ``ExternalShutdownException`` when the context is shut down (SIGINT/SIGTERM).
    Messages of one ready subscription are drained in arrival order before the next.
    """

    def __init__(self, node: Node, *, wake_period_s: float = 1.0) -> None:
        self._node = node
        self._ctx = node.context
        self._gc = SignalHandlerGuardCondition(context=self._ctx)
        self._timeout_ns = int(wake_period_s * 1e9)
        self._subs = list(node.subscriptions)
        self._ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self._ctx.handle)
        self._by_ptr = {s.handle.pointer: s for s in self._subs}

    def spin_once(self, timeout_ns: int | None = None) -> int:
        """Wait once, dispatch every ready message; return how many were dispatched."""
        ws = self._ws
        ws.clear_entities()
        for s in self._subs:
            ws.add_subscription(s.handle)
        ws.add_guard_condition(self._gc.handle)
        ws.wait(self._timeout_ns if timeout_ns is None else timeout_ns)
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

    def spin(self, done: Callable[[], bool] = lambda: False) -> None:
        """Dispatch until ``done()`` or shutdown; call ``node.on_idle()`` (if any) after a quiet wake.

        A node with a wall-clock watchdog defines ``wake_deadline() -> float | None`` (monotonic s)
        and ``on_wake()``: the wait is bounded by that deadline (never below 0, never above the
        wake period; no polling) and ``on_wake()`` runs after every wait, quiet or not.
        """
        node = self._node
        idle = getattr(node, "on_idle", None)
        wake = getattr(node, "on_wake", None)
        deadline = getattr(node, "wake_deadline", None)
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


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """``main()`` of a SCARA node: init, build, ``node.start()`` (if any), spin until SIGINT or ``node.finished``.

    ``start()`` sends the node's first messages (they may wait for subscribers): it runs once the
    node is built, so a failure there is reported on /diagnostics like any later one.
    Exit codes: 0 on SIGINT/SIGTERM or when the node reports ``finished``; 2 when a
    parameter is refused (the message names the parameter); 1 on any other error (logged, and a
    /diagnostics ERROR status naming it once the node is built).
    """
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    loop = None
    stats = None
    code = 0
    try:
        node = factory()
        node.get_logger().info("ready")
        start = getattr(node, "start", None)
        if start is not None:
            start()
        loop = WaitSetLoop(node, wake_period_s=getattr(node, "wake_period_s", 1.0))
        stats = tickstats.attach(node, loop)   # None unless SCARA_TICK_STATS is set
        loop.spin(lambda: bool(getattr(node, "finished", False)))
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except NodeParameterError as exc:
        print(f"[ERROR] {exc}", file=sys.stderr)
        code = 2
    except Exception as exc:  # a fault: log it through the node when there is one
        if node is not None:
            node.get_logger().fatal(f"{type(exc).__name__}: {exc}")
            if isinstance(node, ScaraNode):
                node.fault(node.tick, exc)
        else:
            print(f"[FATAL] {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        if stats is not None:
            stats.dump()
        # the node's own data first (the recorder's bag), then the ROS teardown: a crash in the
        # middleware's teardown (seen once: SIGSEGV) must not cost the bag
        close = getattr(node, "close", None) if node is not None else None
        if close is not None:
            try:
                close()
            except Exception as exc:  # still tear down ROS
                print(f"[ERROR] close: {exc}", file=sys.stderr)
                code = code or 1
        if loop is not None:
            loop.destroy()
        if node is not None:
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except _rclpy.RCLError:   # rclpy's SIGINT handler shut the context down in between (a race seen in CI)
            pass
    return code


class ScaraNode(Node):
    """Node base: parameters, robot file, gated publishers, diagnostics.

    Common parameters: ``robot_file``; ``record`` (bool, default false: wait for the
    recorder's subscriptions before the first message of each topic); ``start_timeout_s``
    (how long a first publish waits for its subscribers). ``use_sim_time`` is rclpy's.
    """

    def __init__(self, name: str, specs: list[Param]) -> None:
        super().__init__(name, start_parameter_services=False)
        common = [
            ROBOT_FILE,
            Param("record", False, "wait for the recorder before publishing"),
            Param("start_timeout_s", 60.0, "bound on the start-up wait for subscribers (s)",
                  lambda v: None if v > 0 else "must be > 0"),
        ]
        self.p = declare_params(self, common + specs)
        self.robot = load_robot_param(self, self.p["robot_file"])
        self._pubs: dict[str, Any] = {}
        self._gated: set[str] = set()
        self.tick = 0      # the tick being computed (for fault reports)
        self._fault_mark = (0, False)

    def publisher(self, topic: str) -> None:
        """Create the publisher of a contract topic (latched for /robot_description)."""
        qos = LATCHED if topic == TOPIC_ROBOT_DESCRIPTION else CONTROL
        self._pubs[topic] = self.create_publisher(topic_class(topic), topic, qos)

    def subscribe(self, topic: str, handler: Callable[[Any], None], *, raw: bool = False) -> None:
        """``raw``: the handler gets the CDR bytes (``scara_ros.rclpy_msgs.*_from_cdr``), no rclpy message."""
        self.create_subscription(topic_class(topic), topic, handler, CONTROL, raw=raw)

    def wait_subscribers(self, topic: str) -> None:
        """Block until every subscriber the graph knows of ``topic`` is matched and the
        contract readers (and the recorder, with ``record``) are among them."""
        pub = self._pubs[topic]
        need = CONTRACT_READERS.get(topic, 0)
        deadline = time.monotonic() + self.p["start_timeout_s"]
        told = False
        while True:
            try:
                infos = self.get_subscriptions_info_by_topic(topic)
            except Exception:  # RCLError once SIGINT/SIGTERM has shut the context down
                if not self.context.ok():
                    raise ExternalShutdownException() from None
                raise
            names = [i.node_name for i in infos]
            others = sum(1 for n in names if n != RECORDER_NODE)
            ok = others >= need and (not self.p["record"] or RECORDER_NODE in names)
            if ok and pub.get_subscription_count() >= len(infos):
                return
            if not self.context.ok():
                raise ExternalShutdownException()
            if not told:
                self.get_logger().info(f"waiting for the subscribers of {topic}")
                told = True
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{topic}: subscribers not ready after {self.p['start_timeout_s']} s "
                    f"(need {need} + {'recorder' if self.p['record'] else 'no recorder'}, graph has {names})")
            time.sleep(0.01)

    def send(self, w: wire.WireMsg) -> None:
        """Publish a wire message (the first one of a topic after :meth:`wait_subscribers`)."""
        if w.topic not in self._gated and w.topic != TOPIC_ROBOT_DESCRIPTION:
            self.wait_subscribers(w.topic)
            self._gated.add(w.topic)
        # CDR bytes of the engine's serialiser (to_msg + rclpy serialisation: ~10x slower for /scara/pwm)
        self._pubs[w.topic].publish(to_msg(w) if w.topic == TOPIC_ROBOT_DESCRIPTION else to_cdr(w))

    def send_diagnostics(self, tick: int, status: Mapping[str, Any], *, level: int = wire.LEVEL_OK,
                         message: str = "") -> None:
        """/diagnostics: this node's status at ``tick``."""
        st = wire.status_from_mapping(self.get_name(), status, level=level, message=message)
        self.send(wire.encode_diagnostics(tick, [st]))

    def fault_appeared(self, core: Any) -> bool:
        """True once after each step on which ``core`` recorded a fault or was disabled from outside
        (docs/faults.md: /diagnostics also on that tick; the in-process engine's ``fault_mark`` rule)."""
        mark = (len(core.faults), core.disabled_by is not None)
        if mark != self._fault_mark:
            self._fault_mark = mark
            return True
        return False

    def fault(self, tick: int, exc: BaseException) -> None:
        """Report a fault on /diagnostics (level ERROR), best effort, before the node dies.

        The node exits right after: the status is published, then its readers' acknowledgement
        awaited (reliable QoS, at most ``FAULT_ACK_S``), or the middleware's teardown may drop it.
        """
        try:
            self.send_diagnostics(tick, {}, level=wire.LEVEL_ERROR, message=f"{type(exc).__name__}: {exc}")
            self._pubs[TOPIC_DIAGNOSTICS].wait_for_all_acked(Duration(seconds=FAULT_ACK_S))
        except Exception:  # the fault itself is what matters
            pass

