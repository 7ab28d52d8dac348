"""Managed bring-up of the block nodes: the ROS 2 lifecycle, as ros2_control's hardware components.

Every block node (scara_ros.host.BlockNode) is an rclpy ``LifecycleNode``: its lifecycle services
(``~/change_state``, ``~/get_state``, ``~/get_available_states``, ``~/get_available_transitions``,
``~/get_transition_graph``) and the ``~/transition_event`` topic are rcl_lifecycle's, served by the
process's wait-set loop (scara_ros.node_base.WaitSetLoop). What each transition does
(docs/ros.md, "Managed bring-up"):

- *configure* (unconfigured -> inactive): declare, load and validate the parameters (robot file,
  job, ...) and build the core; a refused parameter fails the transition (the node stays
  unconfigured, the reason is logged as ``node '<name>': parameter '<p>': <reason>``). Once every
  node of the process is configured, the process builds its host (publishers, subscriptions).
- *activate* (inactive -> active): the first activation of the last node of a process starts its
  ticks (:meth:`scara_ros.host.Host.start`): before it no block runs, nothing is published, the
  plant integrates nothing and the servo generates no PWM: nothing drives the motors. Later
  activations re-arm the block's bridges (:meth:`BlockNode.arm`).
- *deactivate* (active -> inactive): once ticking, the block's bridges go off (servo: PWM off,
  plant: power stage off, both without a fault), its state is kept (the ticks go on: a drive
  does not stop the time); main and axis have no bridges and run on.
- *cleanup* (inactive -> unconfigured): drops the core and the host, before the first tick only
  (after it the transition fails: the run cannot be restarted in place; shut down instead).
- *shutdown* (-> finalized): the bridges go off; the process exits once all its nodes are finalized.

A transition or a fault reset after the first tick is recorded in the bag as a /diagnostics status
of the node at the tick it takes effect (``lifecycle`` = the new state, or ``reset`` = what was
cleared). ``~/reset_fault`` (std_srvs/Trigger) on the servo and the plant clears a tripped
protection once its cause is gone (docs/faults.md, "Fault reset").

Parameter ``autostart`` (bool, default true): configure and activate at start-up (a node started by
hand, ``ros2 run``); the launcher passes false and drives the transitions (scara_bringup.lifecycle).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.lifecycle import TransitionCallbackReturn
from std_srvs.srv import Trigger

from scara_ros.params import NodeParameterError

__all__ = ["ManagedProcess", "declare_autostart", "add_reset_service", "autostart", "SUCCESS"]

SUCCESS, FAILURE, ERROR = (TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE,
                           TransitionCallbackReturn.ERROR)
RESET_SERVICE = "~/reset_fault"
FINALIZED_GRACE_S = 0.3    # every node finalized: the process waits this long (the shutdown's answer) and exits


def declare_autostart(node: Any) -> bool:
    """Declare the node's ``autostart`` parameter (read before configure) and return it."""
    try:
        return bool(node.declare_parameter("autostart", True, ParameterDescriptor(
            description="configure and activate at start-up (false: wait for the lifecycle transitions)")).value)
    except InvalidParameterTypeException:
        raise NodeParameterError(node.get_name(), "autostart", "must be of type bool") from None


class ManagedProcess:
    """The lifecycle of the block nodes of one process: builds the host once every node is configured,
    starts it once every node is active; the wait-set loop's target (:meth:`done`, watchdogs)."""

    def __init__(self, nodes: Sequence[Any], make_host: Callable[[list[Any]], Any]) -> None:
        self.nodes = list(nodes)
        self.make_host = make_host
        self.host: Any = None
        self.loop: Any = None
        self.fatal: BaseException | None = None      # a failure inside a transition: the process dies of it
        self.finished = False
        self.start_pending = False   # every node active: the host starts after the answer (on_wake)
        for n in self.nodes:
            n.process = self
            n.finalized = False

    # ------------------------------------------------------------------ transitions

    def configured(self) -> None:
        if self.host is None and all(n.core is not None for n in self.nodes):
            self.host = self.make_host(self.nodes)
            if self.loop is not None:
                self.loop.refresh()

    def activated(self, node: Any) -> None:
        node.active = True
        h = self.host
        if h is None:
            return
        if h.ticking:
            node.arm(h, True)
            h.emit_status(node, {"lifecycle": "active"})
        elif all(n.active for n in self.nodes):
            # not inside the transition: the start waits for the subscribers and runs what needs no
            # input (a process hosting every block runs the whole run there)
            self.start_pending = True

    def deactivated(self, node: Any) -> None:
        node.active = False
        h = self.host
        if h is not None and h.ticking:
            node.arm(h, False)
            h.emit_status(node, {"lifecycle": "inactive"})

    def cleaned_up(self, node: Any) -> bool:
        """Drop the node's core and the process's host; False once the process ticks."""
        if self.host is not None and self.host.ticking:
            node.get_logger().error("cleanup refused: the run has started (shut the node down instead)")
            return False
        if self.host is not None:
            self.host.destroy()
            self.host = None
            if self.loop is not None:
                self.loop.refresh()
        node.core = None
        _undeclare(node)
        return True

    def shut_down(self, node: Any) -> None:
        if node.active:
            self.deactivated(node)
        node.finalized = True
        self.finished = all(n.finalized for n in self.nodes)

    def reset(self, node: Any) -> tuple[bool, str]:
        h = self.host
        if h is None or not h.ticking:
            return False, "not running: nothing to reset (activate first)"
        ok, message = node.reset_fault(h)
        if ok:
            h.emit_status(node, {"reset": message})
        return ok, message

    # ------------------------------------------------------------------ the loop's target

    def done(self) -> bool:
        return self.fatal is not None or self.finished

    def wake_deadline(self) -> float | None:
        if self.start_pending:
            return time.monotonic()
        h = self.host
        return h.wake_deadline() if h is not None and h.ticking else None

    def on_idle(self) -> None:
        h = self.host
        if h is not None and h.ticking:
            h.on_idle()

    def on_wake(self) -> None:
        h = self.host
        if self.start_pending:
            self.start_pending = False
            if h is not None and all(n.active for n in self.nodes):
                h.start()
        elif h is not None and h.ticking:
            h.on_wake()

    def guarded(self, what: Callable[[], Any]) -> bool:
        """Run ``what`` (host work inside a service callback); an exception becomes the process's
        fatal failure (raised by run_nodes after the dispatch, reported as the node's fault)."""
        try:
            what()
        except Exception as exc:  # noqa: BLE001 - re-raised by run_nodes
            self.fatal = exc
            return False
        return True


def destroy_state_machine(node: Any) -> None:
    """Destroy ``node``'s rcl_lifecycle state machine and its services (before ``destroy_node``)."""
    sm = getattr(node, "_state_machine", None)
    if sm is None:
        return
    own = {node._service_change_state, node._service_get_state, node._service_get_available_states,
           node._service_get_available_transitions, node._service_get_transition_graph}
    node._services[:] = [s for s in node._services if s not in own]
    sm.destroy_when_not_in_use()
    node._state_machine = None


def _undeclare(node: Any) -> None:
    for p in getattr(node, "all_specs", ()):
        if node.has_parameter(p.name):
            node.undeclare_parameter(p.name)


# ---------------------------------------------------------------------- the nodes' callbacks


def on_configure(node: Any, state: Any) -> TransitionCallbackReturn:  # noqa: ARG001
    try:
        node.load()
        node.process.configured()
    except NodeParameterError as exc:
        node.config_error = exc
        node.get_logger().error(str(exc))
        node.core = None
        _undeclare(node)
        return FAILURE
    node.config_error = None
    node.get_logger().info("configured")
    return SUCCESS


def on_activate(node: Any, state: Any) -> TransitionCallbackReturn:  # noqa: ARG001
    ok = node.process.guarded(lambda: node.process.activated(node))
    if ok:
        node.get_logger().info("active")
    return SUCCESS if ok else FAILURE


def on_deactivate(node: Any, state: Any) -> TransitionCallbackReturn:  # noqa: ARG001
    ok = node.process.guarded(lambda: node.process.deactivated(node))
    if ok:
        node.get_logger().info("inactive")
    return SUCCESS if ok else FAILURE


def on_cleanup(node: Any, state: Any) -> TransitionCallbackReturn:  # noqa: ARG001
    return SUCCESS if node.process.cleaned_up(node) else FAILURE


def on_shutdown(node: Any, state: Any) -> TransitionCallbackReturn:  # noqa: ARG001
    node.process.guarded(lambda: node.process.shut_down(node))
    node.get_logger().info("finalized")
    return SUCCESS


def add_reset_service(node: Any) -> Any:
    """``~/reset_fault`` (std_srvs/Trigger) of ``node``: clear its tripped protection once its cause is
    gone (:meth:`BlockNode.reset_fault`); ``success`` false with the reason when refused."""
    def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:  # noqa: ARG001
        out: list[tuple[bool, str]] = []
        if node.process is None or not node.process.guarded(lambda: out.append(node.process.reset(node))):
            out = [(False, "the reset failed (see the node's log)")]
        response.success, response.message = out[0]
        node.get_logger().info(f"reset_fault: {'cleared' if response.success else 'refused'}: {response.message}")
        return response

    return node.create_service(Trigger, RESET_SERVICE, serve)


def autostart(process: ManagedProcess) -> None:
    """Configure, then activate every node of ``process`` (parameter ``autostart``): a refused parameter
    is raised (run_nodes: exit 2), a failure in the activation too."""
    for n in process.nodes:
        if n.trigger_configure() != SUCCESS:
            raise n.config_error or RuntimeError(f"{n.get_name()}: configure failed")
    for n in process.nodes:
        n.trigger_activate()
        if process.fatal is not None:
            raise process.fatal
    process.on_wake()   # the start
