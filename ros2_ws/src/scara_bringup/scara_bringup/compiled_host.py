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
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from scara_common.composition import TOPIC_DIAGNOSTICS, Diagnostics, LockstepError
from scara_common.graph import BLOCKS, readers
from scara_common.records import (
    TOPIC_ENCODER,
    TOPIC_PAYLOAD,
    TOPIC_PWM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SENSORS,
    TOPIC_SETPOINT,
    TOPIC_SPEED_COMMAND,
)
from scara_common.schedule import sample_use
from scara_common.timebase import TICK_NS
from scara_engine import compiled_loop as loop
from scara_engine.compiled import CompiledRunner
from scara_record.blockwriter import REC_HEADER, T
from scara_ros import tickstats
from scara_ros.host import BlockNode, Host
from scara_ros.rclpy_msgs import cdr_stamp_tick, from_cdr

__all__ = ["CompiledHost"]

_TOPIC_OF_CID = {cid: topic for topic, cid in T.items()}
#: the ring (scara_engine.compiled_loop.Rings) of each input topic
_RING_KIND = {TOPIC_SENSORS: "sensors", TOPIC_ENCODER: "encoder", TOPIC_SETPOINT: "setpoint", TOPIC_PAYLOAD: "payload",
              TOPIC_SPEED_COMMAND: "command", TOPIC_PWM: "pwm"}


class CompiledHost(Host):
    """Run ``nodes`` (block nodes of one process) on the compiled runner; see the module docstring."""

    def make_runner(self) -> CompiledRunner:
        blocks = {n.block: n.core for n in self.nodes}
        params = self.nodes[0].robot
        cr = CompiledRunner(params, blocks, end_tick=self.last, block_ticks=256,
                            schedules={n.block: n.schedule for n in self.nodes})
        self._local = set(blocks)
        self.late: dict[str, int] = {}   # per topic: samples that came after the ticks reading them had run
        return cr

    def external_topics(self) -> list[str]:
        local = self._local
        out = []
        for n in self.nodes:
            for i in n.schedule.inputs:
                src = next((s.block for s in BLOCKS.values() if any(o.topic == i.topic for o in s.outputs)), None)
                if src not in local and i.topic not in out:
                    out.append(i.topic)
        return out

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

        def on_raw(data: bytes) -> None:
            stamp = cdr_stamp_tick(data)
            if stamp is not None and stamp % grid:   # no local block reads this sample
                return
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
            self.pump()

        return on_raw

    # ------------------------------------------------------------------ running

    def pump(self) -> None:
        cr = self.runner
        st = self.stats
        while True:
            cr.rec.clear()
            old = st.switch(tickstats.PHASE["step"]) if st is not None else 0
            code = cr.run()
            if st is not None:
                st.switch(old)
            self._publish_records()
            if st is not None:
                st.close_ticks(cr.tick)
            if code != loop.FULL:
                break
        self.tick = cr.tick
        self._watch()

    def _publish_records(self) -> None:
        cr = self.runner
        rec = cr.rec
        nbytes, n, _ = (int(x) for x in rec.io)
        if not n:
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
            for r in order:
                c = cid[r]
                if c >= loop.DIAG_CID:
                    tick, node, status = cr.status(diag_at[r])
                    self._emit(TOPIC_DIAGNOSTICS, tick, Diagnostics(tick, node, status))
                else:
                    pub[c](bytes(buf[off[r] + REC_HEADER:ends[r]]))
            return
        ts = rec.ts[:n].tolist()
        for r in order:      # the same, through Host.publish_data (tick statistics per message)
            c = cid[r]
            if c >= loop.DIAG_CID:
                tick, node, status = cr.status(diag_at[r])
                self._emit(TOPIC_DIAGNOSTICS, tick, Diagnostics(tick, node, status))
                continue
            topic = _TOPIC_OF_CID[c]
            self.publish_data(self._node_of_topic[topic], topic, ts[r] // TICK_NS,
                              bytes(buf[off[r] + REC_HEADER:ends[r]]))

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
        what needs no input yet."""
        self.wait_all_subscribers()
        for n in self.nodes:
            n.get_logger().info("ready")
            if n.block == "plant":
                self.publish(n, TOPIC_ROBOT_DESCRIPTION, 0, n.core.robot_description())
        self.pump()

    def current_node(self) -> BlockNode:
        ph = int(self.runner.cur[1])
        block = {0: "plant", 1: "main", 2: "axis", 3: "servo", 4: "plant"}.get(ph, "plant")
        return next((n for n in self.nodes if n.block == block), self.nodes[0])
