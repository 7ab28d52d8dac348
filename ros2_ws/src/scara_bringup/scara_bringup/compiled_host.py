"""The block nodes of one process on the compiled runner: a tick's compute costs what it costs in the
compiled engine.

:class:`CompiledHost` is :class:`scara_ros.host.Host` with its runner replaced by
:class:`scara_engine.compiled.CompiledRunner` (scara_engine.compiled_loop: the block kernels in
the schedule's order, messages written as records while they are produced): the messages the
local blocks need from other processes are decoded (scara_record.fastcdr) into the runner's
rings; each run goes as far as the inputs allow, and its records are published on their topics by
the nodes that own them, those another process waits for first (the encoder counts for the axis,
the PWM for the plant), then the rest, each topic in its order. /diagnostics placeholders become
the block's ``status()`` of the copied state. The lockstep, the recorded messages and their order
per topic are those of the Python host and of the in-process engines (tests/test_ros_compose.py).

In lockstep the messages no other process waits for (those only the recorder and observers read:
sensors and PWM of a composed drive, the states; /clock excepted, the graph's progress) are
published in batches of
:data:`BATCH_MESSAGES`: a publisher and a reader spend about a third of the CPU per message on a
burst than on messages one by one (docs/ros.md "Recorder"). A batch goes out when it is full, when
the run is done, after a quiet wake of the process (nothing came for the wake period) and when
the host closes; in real time in batches of :data:`REALTIME_BATCH_MESSAGES` (a burst of 32 delays
the master's next ticks by ~0.5 ms, well inside the command slack).

Real time (node parameter ``realtime``, docs/ros.md "Real time"): the process hosting the plant is
the time master: it runs tick k at ``t0 + k * 0.2 ms / rtf`` of the wall clock
(scara_ros.deadlines.WallClock, paced by the wait set's timeout) and never waits for a command;
the other processes run their ticks as their measurement (sensors, encoder) arrives. A command
(PWM, speed command, setpoint, payload) that is not in when the tick needing it runs is a deadline
miss: the runner holds the last value and logs it (scara_engine.compiled_loop.run), the host books
it per link (scara_ros.deadlines.DeadlineBook), reports it in /diagnostics (``rt.*``) and, after
``miss_budget`` misses in a row, trips the receiving node's protection (:meth:`BlockNode.on_deadline`).
"""

from __future__ import annotations

import gc
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from scara_common.composition import TOPIC_DIAGNOSTICS, Diagnostics, LockstepError
from scara_common.faults import Fault
from scara_common.graph import BLOCKS, readers
from scara_common.records import (
    TOPIC_CLOCK,
    TOPIC_ENCODER,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
    TOPIC_SPEED_COMMAND,
)
from scara_common.schedule import sample_use
from scara_common.timebase import TICK_NS, tick_s
from scara_engine import compiled_loop as loop
from scara_engine.compiled import CompiledRunner
from scara_record.blockwriter import REC_HEADER, T
from scara_ros import tickstats
from scara_ros.deadlines import DeadlineBook, WallClock
from scara_ros.host import BlockNode, Host
from scara_ros.rclpy_msgs import cdr_stamp_tick, from_cdr

__all__ = ["CompiledHost"]

_TOPIC_OF_CID = {cid: topic for topic, cid in T.items()}
#: the ring (scara_engine.compiled_loop.Rings) of each input topic
_RING_KIND = {TOPIC_SENSORS: "sensors", TOPIC_ENCODER: "encoder", TOPIC_SETPOINT: "setpoint", TOPIC_PAYLOAD: "payload",
              TOPIC_SPEED_COMMAND: "command", TOPIC_PWM: "pwm"}


#: the deadline inputs of the runner's event log (scara_engine.compiled_loop.EV_*): link name, topic
DEADLINE_LINKS = {loop.EV_PWM: ("plant.pwm", TOPIC_PWM), loop.EV_CMD: ("servo.speed_command", TOPIC_SPEED_COMMAND),
                  loop.EV_SETP: ("axis.setpoint", TOPIC_SETPOINT), loop.EV_PAY: ("plant.payload", TOPIC_PAYLOAD)}
#: a time master this far (wall s) behind its own clock stops with an error: it cannot keep its rtf
#: (an overload), and on SCHED_FIFO catching up forever would starve every other process
OVERLOAD_S = 5.0
#: lockstep: messages no other process waits for, published this many at a time (module docstring);
#: /clock is never held: it is the graph's progress (the recorder's, the launcher's stall diagnosis)
BATCH_MESSAGES = 512
#: real time: the same, in smaller batches (a burst delays the master's next ticks by ~15 us a message)
REALTIME_BATCH_MESSAGES = 32
#: ticks of one run of the runner at most (its record buffer): a burst holds up to BATCH_MESSAGES - 1 +
#: one run's records (tests/test_transport_profile.py checks the Fast DDS profile takes it)
BLOCK_TICKS = 256
_CLOCK_CID = T[TOPIC_CLOCK]
#: the links whose misses trip the receiving node after ``miss_budget`` in a row (the command links of
#: the drive: bridges off); a late setpoint or payload is held and counted only (the axis stops at
#: its last setpoint, the plant keeps its payload)
TRIPPING = ("plant.pwm", "servo.speed_command")
#: the largest tick group of a real-time master (one axis period: the encoder, the command the
#: speed loop waits for, goes out at a group's end)
MAX_GRAIN = 8


class CompiledHost(Host):
    """Run ``nodes`` (block nodes of one process) on the compiled runner; see the module docstring."""

    REALTIME = True

    def make_runner(self) -> CompiledRunner:
        blocks = {n.block: n.core for n in self.nodes}
        params = self.nodes[0].robot
        cr = CompiledRunner(params, blocks, end_tick=self.last, block_ticks=BLOCK_TICKS,
                            schedules={n.block: n.schedule for n in self.nodes})
        cr.warm_up()   # at configure: the first tick (every process waits for it) is not a load
        self._local = set(blocks)
        self._batch: list[tuple[int, bytes]] = []   # (record channel, CDR) not yet published
        self.late: dict[str, int] = {}   # per topic: samples that came after the ticks reading them had run
        p = self.nodes[0].p
        self.realtime = bool(p["realtime"])
        self._batch_max = REALTIME_BATCH_MESSAGES if self.realtime else BATCH_MESSAGES
        self.master = self.realtime and "plant" in blocks
        self.clock: WallClock | None = None          # set when the master starts ticking
        self.book: DeadlineBook | None = None
        self._link_of_topic: dict[str, str] = {}
        self._warming: set[str] = set()              # remote command topics not heard from yet
        if self.realtime:
            links = [(name, topic) for name, topic in DEADLINE_LINKS.values()
                     if name.split(".")[0] in blocks and topic in self.external_topics_of(blocks)]
            self.book = DeadlineBook([name for name, _ in links])
            self._link_of_topic = {topic: name for name, topic in links}
            self._warming = {topic for _, topic in links}
            cr.log_events()             # the start-up in lockstep counts too: every use a hit
            self._budget = int(p["miss_budget"])
            self._tripped: set[str] = set()
            self._trips: list[tuple[BlockNode, str, Fault]] = []
        return cr

    def external_topics_of(self, local: set[str] | dict[str, Any]) -> list[str]:
        """The topics the blocks ``local`` read from other processes."""
        out = []
        for b in local:
            for i in BLOCKS[b].inputs:
                src = next((s.block for s in BLOCKS.values() if any(o.topic == i.topic for o in s.outputs)), None)
                if src not in local and i.topic not in out:
                    out.append(i.topic)
        return out

    def external_topics(self) -> list[str]:
        return self.external_topics_of(self._local)

    def _critical(self) -> set[int]:
        """Record channels (template indices) another process waits for: published first."""
        local = tuple(self._local)
        return {T[t] for t in T if readers(t, besides=local)}

    # ------------------------------------------------------------------ receiving

    def _receiver(self, topic: str) -> Any:
        rings = self.runner.rings
        cr = self.runner
        put = {
            TOPIC_SENSORS: rings.put_sensors, TOPIC_ENCODER: rings.put_encoder, TOPIC_SETPOINT: rings.put_setpoint,
            TOPIC_SPEED_COMMAND: rings.put_command, TOPIC_PWM: rings.put_pwm,
            TOPIC_PAYLOAD: lambda p: rings.put_payload(p.tick, p.kg, cr.constants(float(p.kg))),
        }[topic]
        kind = _RING_KIND[topic]
        inputs = [i for n in self.nodes for i in n.schedule.inputs if i.topic == topic]
        grid = min(i.hold for i in inputs)
        watch = [wd for n in self.nodes for name, wd in n.watchdogs.items()
                 if n.schedule.input(name).topic == topic]
        st = self.stats
        late = self.late
        link = self._link_of_topic.get(topic)
        book = self.book if link is not None else None

        def on_raw(data: bytes) -> None:
            stamp = cdr_stamp_tick(data)
            if stamp is not None and stamp % grid:   # no local block reads this sample
                return
            if book is not None and stamp is not None:
                book.arrived(link, stamp, time.monotonic())
            old = st.switch(tickstats.PHASE["decode"]) if st is not None else 0
            value = from_cdr(topic, data)
            # the lockstep rules of scara_common.composition.Runner.offer: a duplicate is an error, a
            # sample for ticks already run is counted and dropped
            if rings.holds(kind, value.tick):
                raise LockstepError(f"{topic}: duplicate message for tick {value.tick}")
            use = sample_use(inputs, value.tick, cr.tick if not cr.done else cr.end + 1, cr.end)
            if use != "use":
                if use == "late":
                    late[topic] = late.get(topic, 0) + 1
                if st is not None:
                    st.switch(old)
                return
            put(value)
            if st is not None:
                st.switch(old)
                st.arrived(topic, value.tick)
            for wd in watch:
                wd.arm()
            if topic in self._warming:
                self._warming.discard(topic)
                if not self._warming:
                    self._go_realtime()
            if self.clock is None:    # the time master runs its ticks by the clock (on_wake), not on arrival
                self.pump()

        return on_raw

    # ------------------------------------------------------------------ running

    def pump(self) -> None:
        if not self.ticking:     # not every node of the process is active yet (scara_ros.managed)
            return
        cr = self.runner
        st = self.stats
        clock = self.clock
        while True:
            cr.rec.clear()
            old = st.switch(tickstats.PHASE["step"]) if st is not None else 0
            first = cr.tick
            if clock is None:          # lockstep; a real-time master not started yet runs tick 0 only
                code = cr.run(1 if self.master else None)
            else:   # the master: the ticks due, at most one record block, then back to the wait set
                now = time.monotonic()
                behind = now - clock.due(first)
                if behind > OVERLOAD_S and not cr.done:
                    raise RuntimeError(f"real time: {behind:.2f} s behind its own clock at tick {first}: this "
                                       f"process cannot keep rtf {clock.rtf:g} (overload; more than {OVERLOAD_S:g} s)")
                code = cr.run(clock.until(now))
                clock.ran(first, cr.tick, time.monotonic())
            if st is not None:
                st.switch(old)
            self._publish_records()
            if self.book is not None:
                self._book_events()
            if st is not None:
                st.close_ticks(cr.tick)
            if code != loop.FULL or clock is not None:
                break
        self.tick = cr.tick
        self._watch()
        if self.book is not None:
            while self._trips:       # after the records are out: a protection may pump again
                node, name, fault = self._trips.pop(0)
                node.on_deadline(self, name, fault)

    # ------------------------------------------------------------------ real time

    def _book_events(self) -> None:
        """The runner's deadline events into the book; a link over its miss budget trips its node."""
        ev = self.runner.events.take()
        if not len(ev):
            return
        book = self.book
        now = time.monotonic()
        for inp, tick, stamp, hit in ev.tolist():
            name = DEADLINE_LINKS[inp][0]
            n = book.used(name, stamp, bool(hit), now)
            if self._budget and n >= self._budget and name in TRIPPING and name not in self._tripped:
                self._tripped.add(name)
                block, inp_name = name.split(".", 1)
                node = next(x for x in self.nodes if x.block == block)
                fault = Fault(int(tick), block, None, "deadline", (
                    ("link", name), ("consecutive_misses", str(n)), ("miss_budget", str(self._budget))))
                self._trips.append((node, inp_name, fault))

    def deadline_cause(self, link: str) -> str | None:
        """A deadline trip of ``link`` is cleared once its last command was in time."""
        stats = self.book.links.get(link) if self.book is not None else None
        if stats is not None and stats.consecutive:
            return f"{link}: the last {stats.consecutive} commands missed their deadline"
        return None

    def rearm_deadline(self, link: str) -> None:
        if self.book is not None:
            self._tripped.discard(link)

    def _realtime_scheduling(self) -> str:
        """Every thread of the process on SCHED_FIFO at ``realtime_priority`` (the middleware's too: they
        deliver the samples), the garbage collector's pauses out of the way (the objects of the start-up
        frozen, collections rare); returns what was applied."""
        gc.collect()
        gc.freeze()
        gc.set_threshold(100_000, 50, 100)
        prio = int(self.nodes[0].p["realtime_priority"])
        if not prio:
            return "normal"
        try:
            for tid in os.listdir("/proc/self/task"):
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(prio))
        except (OSError, AttributeError) as exc:
            self.nodes[0].get_logger().warning(f"real time without SCHED_FIFO priority {prio}: {exc}")
            return f"normal (SCHED_FIFO {prio} refused: {exc})"
        return f"SCHED_FIFO {prio}"

    def _go_realtime(self) -> None:
        """Every remote command input has delivered its first sample (each is computed from tick 0's
        measurements: the other processes are in their loops): from here on the runner holds what
        is late, and the master, which ran tick 0 only, keeps time from now (tick 1 due)."""
        cr = self.runner
        cr.set_realtime()
        if self.master:
            rtf = float(self.nodes[0].p["rtf"])
            now = time.monotonic()
            grain = self._grain()
            self.clock = WallClock(now, tick_s(1), rtf, grain)
            self.clock.t0 = now - self.clock.period_s
            self.nodes[0].get_logger().info(f"real time from tick {cr.tick}: time master at rtf {rtf:g}, "
                                            f"ticks in groups of {grain}")

    def _grain(self) -> int:
        """The master's tick groups (scara_ros.deadlines.WallClock): the smallest delay of the per-tick
        commands it reads from other processes (the PWM, the speed command), at most one axis period
        (:data:`MAX_GRAIN`), at least one tick; a group per wake instead of a tick per wake cuts the
        master's per-wake cost (the wait, the loop, the publishing) by the group's size."""
        delays = []
        for name in TRIPPING:
            if name in self.book.links:
                block, inp = name.split(".")
                delays += [n.schedule.input(inp).delay for n in self.nodes if n.block == block]
        return max(1, min([MAX_GRAIN, *delays]))

    def _rt_status(self, node_name: str) -> dict[str, str]:
        """The ``rt.*`` /diagnostics values of ``node_name`` (its links; the clock on the master's plant)."""
        block = self._node_of_name[node_name].block
        out: dict[str, str] = {}
        for name, link in self.book.links.items():
            if name.split(".")[0] == block:
                out.update(link.status())
        if self.clock is not None and block == "plant":
            out.update(self.clock.status())
        return out

    def wake_deadline(self) -> float | None:
        d = super().wake_deadline()
        if self.clock is not None and not self.runner.done:
            due = self.clock.wake(self.runner.tick)
            d = due if d is None else min(d, due)
        return d

    def on_wake(self) -> None:
        super().on_wake()
        if self.clock is not None and not self.runner.done:
            self.pump()

    def close(self) -> None:
        """Real time: the process's deadline statistics to ``realtime_stats_dir``/<process>.json; then
        the batched messages, best effort (after SIGINT the context is down, and a reader may be gone)."""
        try:
            self._write_realtime_stats()
        finally:
            if self._batch and self.nodes[0].context.ok():
                try:
                    self.flush_batch()
                except Exception as exc:  # noqa: BLE001 - the process is closing: say so, lose only these
                    self.nodes[0].get_logger().warning(f"{len(self._batch)} batched messages not published: {exc}")

    def _write_realtime_stats(self) -> None:
        d = self.nodes[0].p["realtime_stats_dir"]
        if not self.realtime or not d:
            return
        doc = {"process": "+".join(n.block for n in self.nodes), "master": self.master,
               "scheduling": getattr(self, "scheduling", None),
               "links": self.book.summary(), "clock": self.clock.summary() if self.clock is not None else None,
               "last_tick": self.runner.tick, "late_samples": dict(self.late)}
        path = Path(d) / f"{doc['process']}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=1) + "\n")
        os.replace(tmp, path)

    def _publish_records(self) -> None:
        cr = self.runner
        rec = cr.rec
        nbytes, n, _ = (int(x) for x in rec.io)
        if not n:
            if self._batch and cr.done:   # the last tick ran in an earlier run
                self.flush_batch()
            return
        off, cid = rec.off[:n].tolist(), rec.cid[:n].tolist()
        ends = off[1:] + [nbytes]
        critical = self._critical_cids
        order = range(n) if not critical or not any(c in critical for c in cid) else \
            [r for r in range(n) if cid[r] in critical] + [r for r in range(n) if cid[r] not in critical]
        diag_at, e = {}, 0       # record index -> its diagnostics event
        for r in range(n):
            if cid[r] >= loop.DIAG_CID:
                diag_at[r] = e
                e += 1
        buf = memoryview(rec.buf)
        if self.stats is None:
            pub = self._pub_of_cid
            batch, prompt = self._batch, self._prompt_cids
            for r in order:
                c = cid[r]
                if c >= loop.DIAG_CID:
                    self._emit_status(diag_at[r])
                elif c in prompt:
                    pub[c](bytes(buf[off[r] + REC_HEADER:ends[r]]))
                else:
                    batch.append((c, bytes(buf[off[r] + REC_HEADER:ends[r]])))
            if batch and (len(batch) >= self._batch_max or cr.done):
                self.flush_batch()
            return
        ts = rec.ts[:n].tolist()
        for r in order:      # the same, through Host.publish_data (tick statistics per message)
            c = cid[r]
            if c >= loop.DIAG_CID:
                self._emit_status(diag_at[r])
                continue
            topic = _TOPIC_OF_CID[c]
            self.publish_data(self._node_of_topic[topic], topic, ts[r] // TICK_NS,
                              bytes(buf[off[r] + REC_HEADER:ends[r]]))

    def flush_batch(self) -> None:
        """Publish the batched messages (module docstring), in their order."""
        batch = self._batch
        if batch:
            pub = self._pub_of_cid
            self._batch = []
            for c, data in batch:
                pub[c](data)

    def on_idle(self) -> None:
        """A quiet wake in lockstep (nothing came for the wake period): what is batched goes out, so the
        recorder (and the launcher's stall diagnosis from it) sees every tick run so far. (A real-time
        master's clock wakes are quiet by design: its batches go out by size and at its last tick.)"""
        if self.clock is None:
            self.flush_batch()

    def _emit_status(self, event: int) -> None:
        tick, node, status = self.runner.status(event)
        if self.book is not None:
            status = {**status, **self._rt_status(node)}
        self._emit(TOPIC_DIAGNOSTICS, tick, Diagnostics(tick, node, status))

    @property
    def _prompt_cids(self) -> set[int]:
        """Record channels published at once, never batched: what another process waits for, /clock."""
        p = getattr(self, "_prompt", None)
        if p is None:
            p = self._prompt = self._critical_cids | {_CLOCK_CID}
        return p

    @property
    def _critical_cids(self) -> set[int]:
        c = getattr(self, "_crit", None)
        if c is None:
            c = self._crit = self._critical()
        return c

    @property
    def _pub_of_cid(self) -> dict[int, Any]:
        """Record channel -> ``publish`` of the rclpy publisher of its topic (every output is gated
        before the first tick: :meth:`scara_ros.host.Host.wait_all_subscribers`)."""
        p = getattr(self, "_pubc", None)
        if p is None:
            p = self._pubc = {c: self._held(t) for t, c in T.items() if t in self._node_of_topic}
        return p

    def _held(self, topic: str) -> Callable[[bytes], None]:
        """``publish`` of ``topic``'s publisher, held while a reader stopped (Host.publish_held)."""
        node = self._node_of_topic[topic]
        pub = self._pubs[(node.get_name(), topic)]
        return lambda data: self.publish_held(node, topic, pub, data)

    def _waiting_for(self) -> list[str]:
        """The external topics the runner waits for now (mirror of the loop's checks at its cursor)."""
        cr = self.runner
        if cr.done:
            return []
        k, ph = cr.tick, int(cr.cur[1])
        r, loc = cr.rings, cr.loc
        out = []
        if ph == 3 and loc[3]:
            if not loc[0] and r.sens[k % loop.RING, 0] != k:
                out.append(TOPIC_SENSORS)
            if (k % 5 == 0 or k % 8 == 0) and not loc[2] and not loc[4] and \
                    r.cmd_stamp[(k // 8) % loop.RING] != k - k % 8:
                out.append(TOPIC_SPEED_COMMAND)
        if ph == 4 and loc[0]:
            if k % 80 == 0 and not loc[1] and r.pay_stamp[(k // 80) % loop.RING] != k:
                out.append(TOPIC_PAYLOAD)
            if not loc[3] and r.pwm_meta[k % loop.RING, 0] != k:
                out.append(TOPIC_PWM)
        if ph in (1, 2):
            out.append("(an input of main or axis)")   # no watchdog watches those
        return out

    def _watch(self) -> None:
        waiting = self._waiting_for()
        k = self.runner.tick
        for n in self.nodes:
            for name, wd in n.watchdogs.items():
                topic = n.schedule.input(name).topic
                wd.watch(k if waiting == [topic] else None)

    def emit_diagnostics_now(self, node: BlockNode) -> None:
        """/diagnostics of ``node`` at the current tick (its core was tripped from outside)."""
        k = self.runner.tick
        self._emit(TOPIC_DIAGNOSTICS, k, Diagnostics(k, node.get_name(), node.core.status()))

    def drop_input(self, block: str, name: str) -> None:
        """Stop waiting for ``block``'s input ``name`` (the compiled runner can give up the servo's speed
        command only: the stream a watchdog gives up on)."""
        if (block, name) != ("servo", "speed_command"):
            raise ValueError(f"the compiled host can give up the servo's speed command only, not {block}.{name}")
        self.runner.drop_speed_command()

    def start(self) -> None:
        """/robot_description (the plant's, latched; the compiled runner writes the per-tick messages), then
        what needs no input yet. Real time: the process runs in lockstep until every command input
        from another process has delivered its first sample (start-up: they are all in their loops;
        the master runs tick 0 only meanwhile), then holds what is late; the master starts its clock
        there (:meth:`_go_realtime`)."""
        self.wait_all_subscribers()
        for n in self.nodes:
            n.get_logger().info("ready")
            if n.block == "plant":
                self.publish(n, TOPIC_ROBOT_DESCRIPTION, 0, n.core.robot_description())
        self.ticking = True
        if self.realtime:
            self.scheduling = self._realtime_scheduling()
            if not self._warming:      # nothing to hear from first
                self._go_realtime()
        self.pump()

    def current_node(self) -> BlockNode:
        ph = int(self.runner.cur[1])
        block = {0: "plant", 1: "main", 2: "axis", 3: "servo", 4: "plant"}.get(ph, "plant")
        return next((n for n in self.nodes if n.block == block), self.nodes[0])
