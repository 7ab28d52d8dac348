"""Blocks as ROS 2 nodes: one node per block, any set of them in one process (composition).

A :class:`BlockNode` is one block (main, axis, servo or plant) as its own ROS 2 node, with its own
name, parameters, publishers and /diagnostics. A :class:`Host` runs the block nodes of one process
on the one schedule (:class:`scara_common.composition.Runner`, the in-process engine's runner):

- between co-located blocks values are handed over in-process (no serialisation, no DDS hop), the
  way ros2_control runs hardware and controllers in one loop; every output is still published on
  its topic by its own node, so observers and the recorder see the same messages;
- inputs from other processes come from raw subscriptions (one per topic, CDR decoded by the fast
  parsers of scara_ros.rclpy_msgs); samples no local block reads are dropped before decoding;
- lockstep: a tick runs phase by phase as its inputs arrive, never earlier (docs/interfaces.md);
- the first message of a topic waits until every reader the graph has outside this process (and
  the recorder, with ``record``) is matched, so nothing published at start-up is lost.

Nodes may define wall-clock watchdogs on an input (``watchdogs``): while the runner waits for
that input alone, a :class:`~scara_ros.watchdog.WallWatchdog` runs; on expiry the node's
``on_watchdog(name, fault)`` decides (the servo disables and stops waiting, the plant trips its
power stage and keeps waiting).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from scara_common import msgfields
from scara_common.composition import TOPIC_DIAGNOSTICS, Diagnostics, Runner
from scara_common.faults import Fault
from scara_common.graph import DELAYABLE, MAX_LINK_DELAY, readers, with_link_delays
from scara_common.records import TOPIC_ROBOT_DESCRIPTION
from scara_common.schedule import Schedule
from scara_common.timebase import TICK_NS
from scara_record import fastcdr

from scara_ros import managed, tickstats
from scara_ros.node_base import WaitSetLoop
from scara_ros.params import ROBOT_FILE, NodeParameterError, Param, declare_params, load_robot_param
from scara_ros.qos import CONTROL, LATCHED, use_transport_profile
from scara_ros.rclpy_msgs import cdr_stamp_tick, from_cdr, to_cdr, to_msg, topic_class
from scara_ros.watchdog import WallWatchdog

PUBLISH_RETRY_S = 0.05   # pause between publishes of a held message (each also blocks up to Fast DDS's 100 ms)

__all__ = ["BlockNode", "Host", "run_nodes", "RECORDER_NODE"]

RECORDER_NODE = "scara_recorder"
FAULT_ACK_S = 2.0   # bound on the wait for a dying node's last /diagnostics to be acknowledged

def _delay_check(v: int) -> str | None:
    return None if 0 <= v <= MAX_LINK_DELAY else f"must be 0..{MAX_LINK_DELAY} ticks, got {v}"


def _rtf_check(v: float) -> str | None:
    return None if math.isfinite(v) and 0 < v <= 100 else f"must be a finite number in (0, 100], got {v}"


#: the real-time parameters every block node takes (docs/ros.md, "Real time"); the compiled host
#: (scara_bringup.compiled_host) runs them, the Python host refuses ``realtime``
REALTIME_PARAMS = [
    Param("realtime", False, "run against the wall clock: the process hosting the plant is the time master, "
          "the others act on arrival; command inputs are held when late (deadline misses)"),
    Param("rtf", 1.0, "real-time factor of the wall clock: one 0.2 ms tick per 0.2 ms / rtf of wall time",
          _rtf_check),
    Param("miss_budget", 20, "deadline misses in a row on one command link before the receiving node's "
          "protection trips (bridges off; 0: never)", lambda v: None if v >= 0 else f"must be >= 0, got {v}"),
    Param("realtime_priority", 0, "real time: SCHED_FIFO priority of every thread of the process (1..99; 0: the "
          "normal scheduler), as a drive's control task runs; refused by the OS without CAP_SYS_NICE (then a warning)",
          lambda v: None if 0 <= v <= 99 else f"must be 0..99, got {v}"),
    Param("realtime_stats_dir", "", "directory the process writes its deadline statistics to at exit "
          "(<process>.json; empty: none)"),
]


def _decoder(topic: str) -> Callable[[bytes], Any]:
    """CDR -> the value a block takes (scara_ros.rclpy_msgs.from_cdr)."""
    return lambda data: from_cdr(topic, data)


class BlockNode(LifecycleNode):
    """One block as a ROS 2 managed (lifecycle) node. Subclasses declare their parameters
    (``specs``) and build ``self.core`` in :meth:`configure`.

    Lifecycle (docs/ros.md, "Managed bring-up"; scara_ros.managed): *configure* declares, loads and
    validates the parameters (refused: the transition fails, the node stays unconfigured, the
    reason is logged) and builds the core; *activate* arms the block (the first activation of every
    node of a process starts its ticks); *deactivate* disarms it without losing state. Parameter
    ``autostart`` (default true) makes the node configure and activate itself at start-up, as a node
    started by hand (``ros2 run``) always did; the launcher passes false and drives the transitions.

    Common parameters: ``robot_file``; ``record`` (bool, default false: wait for the recorder's
    subscriptions before the first message of each topic); ``start_timeout_s`` (how long a first
    publish waits for its subscribers). ``last_tick``: the last tick this block runs (None: until
    stopped). ``watchdogs``: input name -> :class:`WallWatchdog` (see :meth:`on_watchdog`).
    """

    def __init__(self, name: str, specs: list[Param]) -> None:
        super().__init__(name, start_parameter_services=False)
        self.block = name.removeprefix("scara_")
        self._specs = specs
        self.autostart = managed.declare_autostart(self)
        self.p: dict[str, Any] = {}
        self.robot: Any = None
        self.core: Any = None
        self.last_tick: int | None = None
        self.watchdogs: dict[str, WallWatchdog] = {}
        self.tick = 0
        self.active = False
        self.process: Any = None      # the scara_ros.managed.ManagedProcess of the node's process
        self.config_error: NodeParameterError | None = None

    def load(self) -> None:
        """Declare and validate the parameters, load the robot file, build the core (:meth:`configure`)."""
        common = [
            ROBOT_FILE,
            Param("record", False, "wait for the recorder before publishing"),
            Param("start_timeout_s", 60.0, "bound on the start-up wait for subscribers (s)",
                  lambda v: None if v > 0 else "must be > 0"),
        ] + [Param(f"link_delay_ticks.{i}", 0, f"ticks from the {i} computed at tick k to the tick it takes "
                   f"effect at, k + d (scara_common.graph.DELAYABLE)", _delay_check)
             for i in DELAYABLE.get(self.block, ())] + REALTIME_PARAMS
        self.all_specs = common + self._specs
        self.p = declare_params(self, self.all_specs)
        self.robot = load_robot_param(self, self.p["robot_file"])
        self.configure()

    def configure(self) -> None:
        """Build ``self.core`` (and ``last_tick``, ``watchdogs``) from ``self.p`` and ``self.robot``."""

    def arm(self, host: Host, on: bool) -> None:
        """Arm (``on``) or disarm the block's bridges once the process ticks (activate / deactivate
        after the start; default: nothing, the block has no power stage)."""

    def reset_fault(self, host: Host) -> tuple[bool, str]:
        """Clear a tripped protection once its cause is gone (``~/reset_fault``): (cleared, message)."""
        return False, "this node has no protection to reset"

    def destroy_node(self) -> None:
        """rclpy's LifecycleNode leaves its state machine to the interpreter's last collection, with the
        services rclpy destroyed already (measured: +0.45 s at exit for 4 nodes, over the launcher's
        1.5 s SIGINT grace under load): the state machine goes first, with its services."""
        managed.destroy_state_machine(self)
        super().destroy_node()

    on_configure = managed.on_configure
    on_activate = managed.on_activate
    on_deactivate = managed.on_deactivate
    on_cleanup = managed.on_cleanup
    on_shutdown = managed.on_shutdown

    @property
    def link_delays(self) -> dict[str, int]:
        """This node's link delays, ``{"plant.pwm": d}`` (scara_common.graph.link_delays)."""
        return {f"{self.block}.{i}": int(self.p[f"link_delay_ticks.{i}"]) for i in DELAYABLE.get(self.block, ())
                if self.p[f"link_delay_ticks.{i}"]}

    @property
    def schedule(self) -> Schedule:
        """The block's schedule behind this node's link delays."""
        s = getattr(self, "_schedule", None)
        if s is None:
            s = self._schedule = with_link_delays(self.link_delays)[self.block]
        return s

    def on_watchdog(self, host: Host, name: str, fault: Fault) -> None:
        """A watchdog on input ``name`` expired (default: nothing)."""

    def on_deadline(self, host: Host, name: str, fault: Fault) -> None:
        """Input ``name`` missed its deadline ``miss_budget`` times in a row (real time): the same
        protection as its watchdog (default: :meth:`on_watchdog`)."""
        self.get_logger().error(f"{fault.message}: too many deadline misses in a row")
        self.on_watchdog(host, name, fault)

    def fault(self, tick: int, exc: BaseException, publish: Callable[[str, Any], None]) -> None:
        """Report a fault on /diagnostics (level ERROR), best effort, before the process dies."""
        try:
            status = {"level": msgfields.LEVEL_ERROR, "message": f"{type(exc).__name__}: {exc}"}
            publish(TOPIC_DIAGNOSTICS, Diagnostics(tick, self.get_name(), status))
        except Exception:  # noqa: BLE001 - the fault itself is what matters
            pass


class Host:
    """Run ``nodes`` (block nodes of one process) on their schedules; see the module docstring."""

    #: whether this host can run against the wall clock (the ``realtime`` parameter)
    REALTIME = False

    def __init__(self, nodes: Sequence[BlockNode], *, stats: tickstats.TickStats | None = None) -> None:
        self.nodes = list(nodes)
        rt = [n for n in self.nodes if n.p["realtime"]]
        if rt and not self.REALTIME:
            raise NodeParameterError(rt[0].get_name(), "realtime", f"{type(self).__name__} runs in lockstep only "
                                     "(real time needs the compiled host, scara_bringup.compose)")
        if rt and len(rt) != len(self.nodes):
            raise NodeParameterError(self.nodes[0].get_name(), "realtime", "must be the same for every node of "
                                     "a process")
        self.stats = stats
        lasts = [n.last_tick for n in self.nodes if n.last_tick is not None]
        self.last = min(lasts) if lasts else None
        self.runner = self.make_runner()
        local = tuple(n.schedule.block for n in self.nodes)
        self._node_of_topic: dict[str, BlockNode] = {}
        # by the graph's node name (the runners' statuses carry it) and by the name it runs under (a
        # node remapped with -r __node:=NAME)
        self._node_of_name = {**{n.schedule.node: n for n in self.nodes}, **{n.get_name(): n for n in self.nodes}}
        self._pubs: dict[tuple[str, str], Any] = {}
        self._need: dict[str, tuple[str, ...]] = {}
        for n in self.nodes:
            for o in n.schedule.outputs:
                self._node_of_topic[o.topic] = n
                self._add_publisher(n, o.topic)
                self._need[o.topic] = readers(o.topic, besides=local)
            self._add_publisher(n, TOPIC_DIAGNOSTICS)
        self._need[TOPIC_DIAGNOSTICS] = ()
        self._gated: set[tuple[str, str]] = set()
        self._subs: list[tuple[BlockNode, Any]] = []
        for topic in self.external_topics():
            reader = next(n for n in self.nodes if any(i.topic == topic for i in n.schedule.inputs))
            self._subs.append((reader, reader.create_subscription(topic_class(topic), topic, self._receiver(topic),
                                                                  CONTROL, raw=True)))
        self.tick = 0
        #: the blocks tick once every node of the process is active (scara_ros.managed): until then the
        #: inputs that arrive are kept and nothing runs (no output, nothing drives the motors)
        self.ticking = False

    def make_runner(self) -> Any:
        """The runner of the blocks (here scara_common.composition.Runner over their Python faces)."""
        return Runner([n.core for n in self.nodes], self._emit, last=self.last,
                      schedules={n.block: n.schedule for n in self.nodes})

    def external_topics(self) -> list[str]:
        """The topics the local blocks read from other processes."""
        return list(self.runner.external)

    # ------------------------------------------------------------------ publishing

    def _add_publisher(self, node: BlockNode, topic: str) -> None:
        qos = LATCHED if topic == TOPIC_ROBOT_DESCRIPTION else CONTROL
        self._pubs[(node.get_name(), topic)] = node.create_publisher(topic_class(topic), topic, qos)

    def _emit(self, topic: str, stamp: int, value: Any) -> None:
        node = self._node_of_name[value.node] if topic == TOPIC_DIAGNOSTICS else self._node_of_topic[topic]
        self.publish(node, topic, stamp, value)

    def publish(self, node: BlockNode, topic: str, stamp: int, value: Any) -> None:
        """Publish ``value`` on ``topic`` at tick ``stamp`` from ``node`` (its first message of a topic
        after :meth:`wait_subscribers`): CDR bytes of the template codec for the fixed-layout topics
        (the reference serialiser's bytes), the message layer for the others."""
        st = self.stats
        old = st.switch(tickstats.PHASE["convert"]) if st is not None else 0
        if topic in fastcdr.ENCODABLE:
            data: Any = fastcdr.encode(topic, stamp, value)
        else:
            w = msgfields.encode(topic, stamp, value)
            data = to_msg(w) if topic == TOPIC_ROBOT_DESCRIPTION else to_cdr(w)
        if st is not None:
            st.switch(old)
        self.publish_data(node, topic, stamp, data)

    def publish_data(self, node: BlockNode, topic: str, stamp: int, data: Any) -> None:
        """Publish a serialised message (CDR bytes, or the rclpy message of /robot_description)."""
        key = (node.get_name(), topic)
        if key not in self._gated and topic != TOPIC_ROBOT_DESCRIPTION:
            self.wait_subscribers(node, topic)
            self._gated.add(key)
        st = self.stats
        if st is None:
            self.publish_held(node, topic, self._pubs[key], data)
            return
        old = st.switch(tickstats.PHASE["publish"])
        t0 = st.t
        self.publish_held(node, topic, self._pubs[key], data)
        st.switch(old)
        st.published(topic, stamp * TICK_NS, t0)

    def publish_held(self, node: Node, topic: str, pub: Any, data: Any) -> None:
        """``pub.publish(data)``; while it fails because a reader stopped taking messages (the reliable
        keep-all history is full: Fast DDS's "cannot publish data" after its blocking time), the
        message is held and published again: the publisher waits with the lockstep instead of dying,
        logs the condition once per episode and counts it (``blocked_publishes``); the launcher's
        stall diagnosis names the stopped process (docs/faults.md). Any other failure, or a failure
        once the context is shut down (SIGINT/SIGTERM), is raised."""
        try:
            pub.publish(data)
            return
        except _rclpy.RCLError as exc:
            if "cannot publish" not in str(exc) or not node.context.ok():
                raise
            first = exc
        self.blocked_publishes = getattr(self, "blocked_publishes", 0) + 1
        node.get_logger().warning(f"publish of {topic} blocked: a reader stopped taking messages ({first}); "
                                  "holding the message until it is taken")
        while True:
            time.sleep(PUBLISH_RETRY_S)
            try:
                pub.publish(data)
                node.get_logger().info(f"publish of {topic} taken again")
                return
            except _rclpy.RCLError as exc:
                if "cannot publish" not in str(exc) or not node.context.ok():
                    raise

    def wait_subscribers(self, node: BlockNode, topic: str) -> None:
        """Block until as many readers as the graph has outside this process (any node may stand in for
        one, e.g. a hardware driver) and, with ``record``, the recorder are matched on ``topic``, and every
        subscriber the graph knows of is."""
        pub = self._pubs[(node.get_name(), topic)]
        need = self._need.get(topic, ())
        record = bool(node.p["record"])
        if not need and not record:
            return
        deadline = time.monotonic() + node.p["start_timeout_s"]
        told = False
        while True:
            try:
                infos = node.get_subscriptions_info_by_topic(topic)
            except Exception:  # RCLError once SIGINT/SIGTERM has shut the context down
                if not node.context.ok():
                    raise ExternalShutdownException() from None
                raise
            names = [i.node_name for i in infos]
            # any node may stand in for a reader of the graph (a hardware driver): count them
            others = sum(1 for n in names if n != RECORDER_NODE)
            ok = others >= len(need) and (not record or RECORDER_NODE in names)
            if ok and pub.get_subscription_count() >= len(infos):
                return
            if not node.context.ok():
                raise ExternalShutdownException()
            if not told:
                node.get_logger().info(f"waiting for the subscribers of {topic}")
                told = True
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{topic}: subscribers not ready after {node.p['start_timeout_s']} s "
                    f"(need {list(need)}{' + the recorder' if record else ''}, graph has {names})")
            time.sleep(0.01)

    # ------------------------------------------------------------------ receiving

    def _receiver(self, topic: str) -> Callable[[bytes], None]:
        decode = _decoder(topic)
        runner = self.runner
        inputs = runner.external[topic]
        holds = sorted({i.hold for i in inputs})
        watch = [(n, name, wd) for n in self.nodes for name, wd in n.watchdogs.items()
                 if n.schedule.input(name).topic == topic]
        st = self.stats

        def on_raw(data: bytes) -> None:
            stamp = cdr_stamp_tick(data)
            if stamp is not None and all(stamp % h for h in holds):   # no reader uses this sample
                return
            if st is not None:
                old = st.switch(tickstats.PHASE["decode"])
                value = decode(data)
                st.switch(old)
                st.arrived(topic, value.tick)
            else:
                value = decode(data)
            for _, _, wd in watch:
                wd.arm()
            if runner.offer(topic, value.tick, value):
                self.pump()

        return on_raw

    # ------------------------------------------------------------------ running

    def pump(self) -> None:
        if not self.ticking:
            return
        st = self.stats
        old = st.switch(tickstats.PHASE["step"]) if st is not None else 0
        self.runner.pump()
        if st is not None:
            st.switch(old)
            st.close_ticks(self.runner.tick)
        self.tick = self.runner.tick
        missing = self.runner.missing()
        for n in self.nodes:
            for name, wd in n.watchdogs.items():
                topic = n.schedule.input(name).topic
                mine = [s for t, s in missing if t == topic]
                wd.watch(mine[0] if mine and len(mine) == len(missing) else None)

    @property
    def finished(self) -> bool:
        return self.runner.done

    def wake_deadline(self) -> float | None:
        ds = [d for n in self.nodes for wd in n.watchdogs.values() if (d := wd.deadline()) is not None]
        return min(ds) if ds else None

    def on_wake(self) -> None:
        for n in self.nodes:
            for name, wd in list(n.watchdogs.items()):
                f = wd.check()
                if f is not None:
                    n.on_watchdog(self, name, f)

    def drop_input(self, block: str, name: str) -> None:
        """Stop waiting for ``block``'s input ``name`` (a watchdog gave up on its stream)."""
        self.runner.drop_input(block, name)

    def emit_diagnostics_now(self, node: BlockNode) -> None:
        """/diagnostics of ``node`` at the current tick if its fault mark changed outside a step."""
        block = node.block
        if self.runner.refresh_diagnostics_mark(block):
            self._emit(TOPIC_DIAGNOSTICS, self.runner.tick, Diagnostics(self.runner.tick, node.get_name(),
                                                                        node.core.status()))

    def emit_status(self, node: BlockNode, extra: Mapping[str, str]) -> None:
        """/diagnostics of ``node`` at the current tick: its core's status and ``extra`` (a lifecycle
        transition or a fault reset, recorded in the bag where it took effect)."""
        k = self.runner.tick
        self._emit(TOPIC_DIAGNOSTICS, k, Diagnostics(k, node.get_name(), {**node.core.status(), **extra}))

    def deadline_cause(self, link: str) -> str | None:
        """Why a deadline trip of ``link`` cannot be cleared now (lockstep: never tripped), else None."""
        return None

    def rearm_deadline(self, link: str) -> None:
        """After a fault reset: ``link``'s misses may trip again (lockstep: nothing to do)."""

    def destroy(self) -> None:
        """Drop the publishers and subscriptions (a cleanup before the first tick)."""
        for (name, _), pub in self._pubs.items():
            self._node_of_name[name].destroy_publisher(pub)
        for node, sub in self._subs:
            node.destroy_subscription(sub)
        self._pubs.clear()
        self._subs.clear()

    def wait_acked(self, node: BlockNode, topic: str, timeout_s: float) -> bool:
        """Wait (at most ``timeout_s``) until every matched reader acknowledged ``node``'s messages on
        ``topic`` (reliable QoS); False on timeout or error. A dying node calls it for its last words."""
        try:
            return bool(self._pubs[(node.get_name(), topic)].wait_for_all_acked(Duration(seconds=timeout_s)))
        except Exception:  # noqa: BLE001 - best effort, the process is going down
            return False

    def current_node(self) -> BlockNode:
        """The node whose block the runner is at (the one a failure is reported on)."""
        block = self.runner.order[min(self.runner._phase, len(self.runner.order) - 1)].block
        return next(n for n in self.nodes if n.schedule.block == block)

    def wait_all_subscribers(self) -> None:
        """:meth:`wait_subscribers` of every output of every node, before the first message: a run
        that has started ticking never waits for discovery (an endpoint matched late would stall it
        mid-run and count in its wall time)."""
        for (name, topic) in self._pubs:
            if topic != TOPIC_ROBOT_DESCRIPTION and (name, topic) not in self._gated:
                self.wait_subscribers(self._node_of_name[name], topic)
                self._gated.add((name, topic))

    def close(self) -> None:
        """At process exit, before the ROS teardown (default: nothing)."""

    def on_idle(self) -> None:
        """A quiet wake of the process's loop: nothing came for its wake period (default: nothing)."""

    def start(self) -> None:
        """Once every output is matched, run what needs no input yet (tick 0 of the blocks, the
        plant's first outputs)."""
        self.wait_all_subscribers()
        for n in self.nodes:
            n.get_logger().info("ready")
        self.ticking = True
        self.pump()


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None,
              host_class: type[Host] | None = None) -> int:
    """``main()`` of a process of block nodes (or the recorder): init, build, spin until SIGINT/SIGTERM
    or a failure (past their last tick the blocks wait idle).

    ``host_class``: the host of the block nodes (default :class:`Host`). Exit codes: 0 on
    SIGINT/SIGTERM; 2 when a
    parameter is refused (the message names node and parameter); 1 on any other error (reported on
    /diagnostics as ERROR by the node whose block failed, acknowledged by its readers before the
    teardown, at most ``FAULT_ACK_S``).
    """
    use_transport_profile()
    rclpy.init(args=sys.argv if args is None else args)
    prof = tickstats.profiler()
    nodes: list[Node] = []
    proc: managed.ManagedProcess | None = None
    loop = None
    stats = None
    code = 0

    def current_host() -> Host | None:
        return proc.host if proc is not None else None

    try:
        for f in factories:
            nodes.append(f())
        blocks = [n for n in nodes if isinstance(n, BlockNode)]
        stats = tickstats.enabled("+".join(n.get_name() for n in nodes))
        if blocks:   # managed nodes (scara_ros.managed): the host is built at configure, started at activate
            cls = host_class or Host
            proc = managed.ManagedProcess(blocks, lambda ns: cls(ns, stats=stats))
            loop = proc.loop = WaitSetLoop(nodes, stats=stats)
            if all(n.autostart for n in blocks):
                managed.autostart(proc)
            else:
                for n in blocks:
                    n.get_logger().info("unconfigured: waiting for the lifecycle transitions (autostart false)")
            loop.spin(proc, proc.done)   # past their last tick the nodes stay up (the launcher stops them)
            if proc.fatal is not None:
                raise proc.fatal
            time.sleep(managed.FINALIZED_GRACE_S)   # every node finalized: the last answer leaves first
        else:
            for n in nodes:
                n.get_logger().info("ready")
            loop = WaitSetLoop(nodes, wake_period_s=getattr(nodes[0], "wake_period_s", 1.0), stats=stats)
            loop.spin(nodes[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except NodeParameterError as exc:
        print(f"[ERROR] {exc}", file=sys.stderr)
        code = 2
    except Exception as exc:  # a fault: log it through the node whose block failed
        if nodes and not nodes[0].context.ok():   # SIGINT/SIGTERM shut the context down mid-call (e.g. a publish)
            code = 0
        elif (host := current_host()) is not None:
            node = host.current_node()
            node.get_logger().fatal(f"{type(exc).__name__}: {exc}")
            node.fault(host.tick, exc, lambda t, v: host._emit(t, host.tick, v))   # type: ignore[union-attr]
            host.wait_acked(node, TOPIC_DIAGNOSTICS, FAULT_ACK_S)   # before the teardown can drop it
            code = 1
        elif nodes:
            nodes[0].get_logger().fatal(f"{type(exc).__name__}: {exc}")
            code = 1
        else:
            print(f"[FATAL] {type(exc).__name__}: {exc}", file=sys.stderr)
            code = 1
    finally:
        if (host := current_host()) is not None:
            try:
                host.close()
            except Exception as exc:  # noqa: BLE001 - still close the nodes
                print(f"[ERROR] host close: {exc}", file=sys.stderr)
        if stats is not None:
            stats.dump()
        if prof is not None:
            tickstats.dump_profile(prof, "+".join(n.get_name() for n in nodes) or "node")
        # the nodes' own data first (the recorder's bag), then the ROS teardown: a crash in the
        # middleware's teardown (seen once: SIGSEGV) must not cost the bag
        for n in nodes:
            close = getattr(n, "close", None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # still tear down ROS
                    print(f"[ERROR] close: {exc}", file=sys.stderr)
                    code = code or 1
        if loop is not None:
            loop.destroy()
        for n in nodes:
            n.destroy_node()
        try:
            rclpy.try_shutdown()
        except _rclpy.RCLError:   # rclpy's SIGINT handler shut the context down in between (a race seen in CI)
            pass
    return code


def node_parameters(params: Mapping[str, Any]) -> list[str]:
    """``--ros-args -p`` arguments of a parameter mapping (the launcher's and tests' helper)."""
    out = []
    for k, v in params.items():
        out += ["-p", f"{k}:={'true' if v is True else 'false' if v is False else v}"]
    return out
