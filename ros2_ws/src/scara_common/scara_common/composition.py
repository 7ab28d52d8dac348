"""Blocks composed on the one schedule: the runner both the in-process engine and the ROS hosts use.

A block (main, axis, servo, plant) is a Python object with a ``SCHEDULE``
(:class:`scara_common.schedule.Schedule`) and

- feedthrough blocks: ``io(tick, inputs) -> [(topic, value), ...]``: one step on the inputs
  of the tick (a dict keyed by input name), the outputs to publish in order;
- a block without feedthrough (the plant): ``publish(tick) -> [(topic, value), ...]`` (its
  outputs from the state at the tick), ``take(tick, inputs)`` and ``update(tick)`` (integrate to
  the next tick);
- all: ``status()`` (the /diagnostics values) and ``faults`` / ``disabled_by`` (the fault mark).

:class:`Runner` runs a set of blocks tick by tick in :func:`~scara_common.schedule.update_order`.
Values move between co-located blocks by hand-over (no serialisation); inputs from outside (topics
no block of the set publishes) are :meth:`Runner.offer`-ed, and the runner waits for them: a tick
runs phase by phase as far as its inputs allow (lockstep: nothing runs before the inputs stamped for
it are in, ticks in order). Every output and each block's /diagnostics (its grid, plus the sample on
which a fault appeared) go to ``emit(topic, stamp, value)`` in publication order.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from scara_common.schedule import FaultMark, Phase, Schedule, sample_use, update_order

__all__ = ["Runner", "Diagnostics", "LockstepError", "TOPIC_DIAGNOSTICS"]

TOPIC_DIAGNOSTICS = "/diagnostics"

Emit = Callable[[str, int, Any], None]


class LockstepError(RuntimeError):
    """A message broke the lockstep contract (duplicate, stale or off-grid stamp)."""


@dataclass(frozen=True)
class Diagnostics:
    """One block's /diagnostics sample: its node name and ``status()`` at ``tick``."""

    tick: int
    node: str
    status: Mapping[str, str]


class Runner:
    """Run ``blocks`` from ``first`` to ``last`` (inclusive) on their schedules.

    ``schedules`` (optional): per block name a schedule that replaces the block's own (e.g. with
    link delays). ``last`` None: run until stopped. A block without feedthrough is not updated at
    ``last`` (the run ends on its outputs of that tick).
    """

    def __init__(self, blocks: Sequence[Any], emit: Emit, *, first: int = 0, last: int | None = None,
                 schedules: Mapping[str, Schedule] | None = None) -> None:
        self.schedules = [dict(schedules or {}).get(b.SCHEDULE.block, b.SCHEDULE) for b in blocks]
        self.blocks = {s.block: b for s, b in zip(self.schedules, blocks, strict=True)}
        self.order: list[Phase] = update_order(self.schedules)
        self.emit = emit
        self.tick = first
        self.last = last
        self._phase = 0
        internal = {o.topic for s in self.schedules for o in s.outputs}
        #: topics some block of the set needs from outside, with the inputs that read them
        self.external: dict[str, list[Any]] = {}
        #: how many ticks back a topic's samples may still be used
        self._lookback: dict[str, int] = {}
        for s in self.schedules:
            for i in s.inputs:
                if i.topic not in internal:
                    self.external.setdefault(i.topic, []).append(i)
                self._lookback[i.topic] = max(self._lookback.get(i.topic, 0), i.delay + i.hold)
        self._box: dict[str, dict[int, Any]] = {t: {} for t in self._lookback}
        self._marks = {s.block: FaultMark() for s in self.schedules}
        #: external samples that arrived after the ticks that read them had run, per topic
        self.late: dict[str, int] = {}
        self._boxes = list(self._box.items())
        self._compile()

    # ------------------------------------------------------------------ inputs

    @property
    def done(self) -> bool:
        return self.last is not None and self.tick > self.last

    def offer(self, topic: str, stamp: int, value: Any) -> bool:
        """An external input sample arrived. False if no tick of this run reads it: off every
        reader's hold grid or past the last tick (ignored), or for ticks already run (counted in
        ``late``)."""
        inputs = self.external.get(topic)
        if inputs is None:
            return False
        box = self._box[topic]
        if stamp in box:
            raise LockstepError(f"{topic}: duplicate message for tick {stamp}")
        use = sample_use(inputs, stamp, self.tick, self.last)
        if use != "use":
            if use == "late":
                self.late[topic] = self.late.get(topic, 0) + 1
            return False
        box[stamp] = value
        return True

    def missing(self) -> list[tuple[str, int]]:
        """(topic, stamp) the runner waits for before it can go on (empty: not waiting)."""
        if self.done:
            return []
        ph = self.order[self._phase]
        s = ph.schedule
        if ph.kind == "output" or not s.due(self.tick):
            return []
        return [(i.topic, i.stamp_for(self.tick)) for i in s.inputs
                if i.needed_at(self.tick) and i.stamp_for(self.tick) not in self._box[i.topic]]

    # ------------------------------------------------------------------ running

    def pump(self, stop: Callable[[int], bool] | None = None, until: int | None = None) -> int:
        """Run phases as far as the inputs allow; returns the number of ticks completed.

        ``stop(tick)``, if given, is asked before each block update at a tick; True ends the run
        there (the runner is then ``done``, the tick's outputs published, the update not made).
        ``until``: stop before tick ``until`` (ticks before it are complete; the run can go on).
        """
        n = 0
        plan = self._plan
        nph = len(plan)
        while not self.done and (until is None or self.tick < until):
            k = self.tick
            while self._phase < nph:
                ph = plan[self._phase]
                if k % ph[2] == 0 and not self._run(ph, k, stop):
                    return n
                self._phase += 1
            self._phase = 0
            self._prune(k)
            self.tick = k + 1
            n += 1
        return n

    def _compile(self) -> None:
        """The per-phase plan of :meth:`pump`: (kind, block, period, inputs, schedule) with the inputs as
        (name, box, hold, delay, when) tuples, so a tick costs no attribute look-ups."""
        self._plan = []
        for ph in self.order:
            s = ph.schedule
            ins = tuple((i.name, self._box[i.topic], i.hold, i.delay, i.when) for i in s.inputs)
            self._plan.append((ph.kind, self.blocks[s.block], s.period, ins, s))

    def _inputs(self, ins: tuple, k: int) -> dict[str, Any] | None:
        out = {}
        for name, box, hold, delay, when in ins:
            t = k - delay
            if t < 0:
                continue
            for w in when:
                if k % w == 0:
                    break
            else:
                continue
            v = box.get(t - t % hold, _MISSING)
            if v is _MISSING:
                return None
            out[name] = v
        return out

    def _run(self, ph: tuple, k: int, stop: Callable[[int], bool] | None) -> bool:
        kind, b, _, ins, s = ph
        if kind == "output":
            self._publish(b.publish(k), k)
            return True
        got = self._inputs(ins, k) if ins else {}
        if got is None:
            return False
        if kind == "step":
            self._publish(b.io(k, got), k)
            self._diagnostics(s, b, k)
            return True
        b.take(k, got)
        self._diagnostics(s, b, k)
        if k == self.last or (stop is not None and stop(k)):
            self.last = k
            return True
        b.update(k)
        return True

    def _publish(self, outs: Iterable[tuple[str, Any]], k: int) -> None:
        emit, boxes = self.emit, self._box
        for topic, value in outs:
            box = boxes.get(topic)
            if box is not None:
                box[k] = value
            emit(topic, k, value)

    def _diagnostics(self, s: Schedule, b: Any, k: int) -> None:
        if (s.diagnostics and k % s.diagnostics_period == 0) or self._marks[s.block].changed(b):
            self.emit(TOPIC_DIAGNOSTICS, k, Diagnostics(k, s.node, b.status()))

    def _prune(self, k: int) -> None:
        """Drop the sample that no tick after ``k`` can read any more (stamps leave one per tick)."""
        for topic, box in self._boxes:
            if box:
                box.pop(k + 1 - self._lookback[topic], None)

    def drop_input(self, block: str, name: str) -> None:
        """Stop needing ``block``'s input ``name`` from now on (a watchdog gave up on its stream):
        its samples are no longer waited for (and no longer handed to the block)."""
        i = [s.block for s in self.schedules].index(block)
        inp = self.schedules[i].input(name)
        self.schedules[i] = self.schedules[i].without(name)
        self.order = update_order(self.schedules)
        self._compile()
        readers = [x for x in self.external.get(inp.topic, []) if x is not inp]
        if readers:
            self.external[inp.topic] = readers
        else:
            self.external.pop(inp.topic, None)

    def refresh_diagnostics_mark(self, block: str) -> bool:
        """True once if ``block``'s fault mark changed outside a step (a node's watchdog tripped it)."""
        return self._marks[block].changed(self.blocks[block])


_MISSING = object()
