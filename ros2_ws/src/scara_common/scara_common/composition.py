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

from scara_common.schedule import FaultMark, Phase, Schedule, diagnostics_due, update_order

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
        on_grid = [i for i in inputs if stamp % i.hold == 0]
        if not on_grid or (self.last is not None and all(stamp + i.delay > self.last for i in on_grid)):
            return False    # no reader's grid, or for ticks after the run
        if all(stamp + i.delay + i.hold - 1 < self.tick for i in on_grid):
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
        order, nph = self.order, len(self.order)
        while not self.done and (until is None or self.tick < until):
            k = self.tick
            while self._phase < nph:
                ph = order[self._phase]
                s = ph.schedule
                if s.due(k) and not self._run(ph, k, stop):
                    return n
                self._phase += 1
            self._phase = 0
            self._prune(k)
            self.tick = k + 1
            n += 1
        return n

    def _inputs(self, s: Schedule, k: int) -> dict[str, Any] | None:
        out = {}
        for i in s.inputs:
            if i.needed_at(k):
                v = self._box[i.topic].get(i.stamp_for(k), _MISSING)
                if v is _MISSING:
                    return None
                out[i.name] = v
        return out

    def _run(self, ph: Phase, k: int, stop: Callable[[int], bool] | None) -> bool:
        s = ph.schedule
        b = self.blocks[s.block]
        if ph.kind == "output":
            self._publish(b.publish(k), k)
            return True
        ins = self._inputs(s, k)
        if ins is None:
            return False
        if ph.kind == "step":
            self._publish(b.io(k, ins), k)
            self._diagnostics(s, b, k)
            return True
        b.take(k, ins)
        self._diagnostics(s, b, k)
        if k == self.last or (stop is not None and stop(k)):
            self.last = k
            return True
        b.update(k)
        return True

    def _publish(self, outs: Iterable[tuple[str, Any]], k: int) -> None:
        emit = self.emit
        for topic, value in outs:
            box = self._box.get(topic)
            if box is not None:
                box[k] = value
            emit(topic, k, value)

    def _diagnostics(self, s: Schedule, b: Any, k: int) -> None:
        if self._marks[s.block].changed(b) or diagnostics_due(s, k):
            self.emit(TOPIC_DIAGNOSTICS, k, Diagnostics(k, s.node, b.status()))

    def _prune(self, k: int) -> None:
        """Drop the sample that no tick after ``k`` can read any more (stamps leave one per tick)."""
        for topic, box in self._box.items():
            if box:
                box.pop(k + 1 - self._lookback[topic], None)

    def drop_input(self, block: str, name: str) -> None:
        """Stop needing ``block``'s input ``name`` from now on (a watchdog gave up on its stream):
        its samples are no longer waited for (and no longer handed to the block)."""
        i = [s.block for s in self.schedules].index(block)
        inp = self.schedules[i].input(name)
        self.schedules[i] = self.schedules[i].without(name)
        self.order = update_order(self.schedules)
        readers = [x for x in self.external.get(inp.topic, []) if x is not inp]
        if readers:
            self.external[inp.topic] = readers
        else:
            self.external.pop(inp.topic, None)

    def refresh_diagnostics_mark(self, block: str) -> bool:
        """True once if ``block``'s fault mark changed outside a step (a node's watchdog tripped it)."""
        return self._marks[block].changed(self.blocks[block])


_MISSING = object()
