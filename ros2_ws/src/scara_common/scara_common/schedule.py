"""The one schedule: each block declares its rates and ports here, everything else is derived.

A block (main, axis, servo, plant) declares a :class:`Schedule`: its period in ticks (0.2 ms),
its inputs (which topic, on what hold grid, at which ticks it needs them, after what delay) and
its outputs (topic and period). From these declarations alone this module derives what the
engines, the nodes, the launcher and the recorder need, so none of them restates a period:

- :func:`update_order`: the order of the blocks within one tick (data dependencies, Drake-style:
  a block without direct feedthrough, the plant, publishes its outputs from its state first and
  is updated last);
- :meth:`Input.stamp_for` / :meth:`Input.needed_at`: the lockstep rule of a node (which sample of
  each input tick k uses, and whether it needs one at all);
- :func:`diagnostics_ticks`: where a block publishes /diagnostics (its own samples on the 10 Hz
  grid, plus the sample on which a fault appeared: :class:`FaultMark`);
- :func:`expected_counts`: how many messages a complete run records per topic;
- :func:`stalled_block`: which block a stalled lockstep graph waits for.

Hold rule (as Drake's discrete systems): an input sampled at tick s is in force for
``hold`` ticks; at tick k a block uses the value stamped ``hold * floor((k - delay) / hold)``.
``delay`` is the link delay in ticks: a sample of tick s takes effect at tick s + delay.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from scara_common.timebase import DIAGNOSTICS_TICKS

__all__ = [
    "Input",
    "Output",
    "Schedule",
    "Phase",
    "FaultMark",
    "update_order",
    "diagnostics_ticks",
    "diagnostics_due",
    "expected_counts",
    "stalled_block",
    "next_step",
    "check_graph",
    "sample_use",
]


@dataclass(frozen=True)
class Input:
    """One sample-and-hold input of a block.

    ``name``: the block's name for it; ``topic``: the topic that carries it; ``hold``: ticks a
    sample stays in force; ``when``: the block needs the input at ticks k with k % w == 0 for
    some w in ``when``; ``delay``: ticks from a sample to the tick that uses it.
    """

    name: str
    topic: str
    hold: int = 1
    when: tuple[int, ...] = (1,)
    delay: int = 0

    def __post_init__(self) -> None:
        if self.hold < 1 or not self.when or min(self.when) < 1 or self.delay < 0:
            raise ValueError(f"input {self.name!r}: hold and when must be >= 1 tick, delay >= 0")

    def stamp_for(self, tick: int) -> int:
        """Stamp of the sample in force at ``tick`` (negative: none exists yet)."""
        k = tick - self.delay
        return k - k % self.hold

    def needed_at(self, tick: int) -> bool:
        """Does the block need this input to compute ``tick``?"""
        return self.stamp_for(tick) >= 0 and any(tick % w == 0 for w in self.when)

    def with_delay(self, delay: int) -> Input:
        """The same input behind a link of ``delay`` more ticks."""
        return Input(self.name, self.topic, self.hold, self.when, self.delay + delay)


@dataclass(frozen=True)
class Output:
    """A topic a block publishes at its samples k with k % ``period`` == 0 (``period`` 0: once, at tick 0)."""

    topic: str
    period: int

    def due(self, tick: int) -> bool:
        return tick == 0 if self.period == 0 else tick % self.period == 0


@dataclass(frozen=True)
class Schedule:
    """The declared schedule of one block.

    ``period``: the block runs at ticks k with k % period == 0. ``feedthrough``: the outputs of
    tick k depend on its inputs of tick k (controllers); False: the outputs come from the state
    (the plant: sensed at k, then updated over [t_k, t_k+1) with the inputs of k). ``primary``:
    the output whose stamp shows how far the block has got (stall diagnosis).
    """

    block: str
    node: str
    period: int
    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...]
    primary: str
    feedthrough: bool = True
    diagnostics: bool = True

    def __post_init__(self) -> None:
        if self.period < 1:
            raise ValueError(f"{self.block}: period must be >= 1 tick")
        names = [i.name for i in self.inputs]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.block}: duplicate input names {names}")
        if self.primary not in {o.topic for o in self.outputs}:
            raise ValueError(f"{self.block}: primary output {self.primary} is not one of its outputs")
        for o in self.outputs:
            if o.period and o.period % self.period:
                raise ValueError(f"{self.block}: output {o.topic} every {o.period} ticks is off its "
                                 f"{self.period}-tick grid")

    def due(self, tick: int) -> bool:
        """Does the block run at ``tick``?"""
        return tick % self.period == 0

    def input(self, name: str) -> Input:
        for i in self.inputs:
            if i.name == name:
                return i
        raise KeyError(f"{self.block} has no input {name!r} (inputs: {[i.name for i in self.inputs]})")

    def output(self, topic: str) -> Output:
        for o in self.outputs:
            if o.topic == topic:
                return o
        raise KeyError(f"{self.block} does not publish {topic}")

    @property
    def diagnostics_period(self) -> int:
        """/diagnostics grid: the block's own samples on the 10 Hz grid, lcm(period, 500) ticks."""
        return math.lcm(self.period, DIAGNOSTICS_TICKS)

    def without(self, name: str) -> Schedule:
        """This schedule without input ``name`` (a watchdog gave up on its stream)."""
        self.input(name)
        return Schedule(self.block, self.node, self.period, tuple(i for i in self.inputs if i.name != name),
                        self.outputs, self.primary, self.feedthrough, self.diagnostics)

    def with_delays(self, delays: Mapping[str, int]) -> Schedule:
        """This schedule with extra link delays (ticks) on the named inputs."""
        unknown = set(delays) - {i.name for i in self.inputs}
        if unknown:
            raise KeyError(f"{self.block}: no input {sorted(unknown)} (inputs: {[i.name for i in self.inputs]})")
        ins = tuple(i.with_delay(int(delays[i.name])) if i.name in delays else i for i in self.inputs)
        return Schedule(self.block, self.node, self.period, ins, self.outputs, self.primary, self.feedthrough,
                        self.diagnostics)


@dataclass(frozen=True)
class Phase:
    """One entry of the update order: ``block`` in its ``"output"`` phase (a non-feedthrough block
    publishing from its state), its ``"update"`` phase, or its ``"step"`` (feedthrough block)."""

    schedule: Schedule
    kind: str

    @property
    def block(self) -> str:
        return self.schedule.block


def update_order(graph: Sequence[Schedule]) -> list[Phase]:
    """The order of the phases within one tick, from the data dependencies.

    A phase that reads a topic with no delay runs after the phase that publishes it in the same
    tick: a feedthrough block after its producers; a non-feedthrough block's output phase first
    (it reads nothing), its update phase after the producers of its inputs and as late as possible.
    Among phases free to run, outputs go first, updates last, ties keep the declaration order of
    ``graph``. Raises ValueError on an algebraic loop.
    """
    check_graph(graph)
    phases: list[Phase] = []
    for s in graph:
        phases += [Phase(s, "output"), Phase(s, "update")] if not s.feedthrough else [Phase(s, "step")]
    publishes = {}
    for ph in phases:
        if ph.kind in ("output", "step"):
            for o in ph.schedule.outputs:
                publishes[o.topic] = ph
    deps: dict[int, set[int]] = {}
    for n, ph in enumerate(phases):
        need = set()
        if ph.kind in ("update", "step"):
            for i in ph.schedule.inputs:
                src = publishes.get(i.topic)
                if i.delay == 0 and src is not None and src is not ph:
                    need.add(phases.index(src))
        if ph.kind == "update":
            need.add(phases.index(Phase(ph.schedule, "output")))
        deps[n] = need
    order: list[Phase] = []
    done: set[int] = set()
    while len(order) < len(phases):
        ready = [n for n in range(len(phases)) if n not in done and deps[n] <= done]
        if not ready:
            left = [f"{phases[n].block}.{phases[n].kind}" for n in range(len(phases)) if n not in done]
            raise ValueError(f"algebraic loop: {left} each wait for another's output of the same tick")
        # outputs from state first (they read nothing), a block's update as late as possible (the plant
        # integrates last); ties keep the declaration order
        n = min(ready, key=lambda m: ({"output": 0, "step": 1, "update": 2}[phases[m].kind], m))
        done.add(n)
        order.append(phases[n])
    return order


def sample_use(inputs: Iterable[Input], stamp: int, tick: int, last: int | None) -> str:
    """How a runner now at ``tick`` (its last tick ``last``, None: unbounded) uses an input sample
    stamped ``stamp`` whose readers are ``inputs``: "use" (a tick still to run reads it), "late"
    (every tick that reads it has run), "ignore" (on no reader's hold grid, or after the run)."""
    late = False
    for i in inputs:
        if stamp % i.hold:
            continue                # not on this reader's grid
        first = stamp + i.delay     # the ticks that read it: [first, first + hold)
        if last is not None and first > last:
            continue                # after the run
        if first + i.hold - 1 < tick:
            late = True             # those ticks have run
            continue
        return "use"
    return "late" if late else "ignore"


def check_graph(graph: Sequence[Schedule]) -> None:
    """Every input's topic is published by exactly one block, on a grid its hold can use."""
    producers: dict[str, Schedule] = {}
    for s in graph:
        for o in s.outputs:
            if o.topic in producers:
                raise ValueError(f"{o.topic} is published by both {producers[o.topic].block} and {s.block}")
            producers[o.topic] = s
    for s in graph:
        for i in s.inputs:
            src = producers.get(i.topic)
            if src is None:
                continue   # an external input (e.g. a hardware driver's topic)
            period = src.output(i.topic).period
            if period and i.hold % period:
                raise ValueError(f"{s.block}.{i.name}: hold {i.hold} ticks is not a multiple of the "
                                 f"{period}-tick grid of {i.topic}")


# --------------------------------------------------------------------------- diagnostics


def diagnostics_due(schedule: Schedule, tick: int) -> bool:
    """On the block's /diagnostics grid at ``tick`` (a fault that appeared adds its own sample)."""
    return schedule.diagnostics and tick % schedule.diagnostics_period == 0


def diagnostics_ticks(schedule: Schedule, stop_tick: int) -> range:
    """The grid ticks in [0, stop_tick] at which the block publishes /diagnostics."""
    return range(0, stop_tick + 1, schedule.diagnostics_period) if schedule.diagnostics else range(0)


@dataclass
class FaultMark:
    """The rule "/diagnostics also on the sample at which a fault appeared" (docs/faults.md).

    ``changed(core)`` is true once after each step on which ``core`` recorded a fault or was
    disabled from outside: its (number of faults, disabled) pair differs from the last one seen.
    """

    mark: tuple[int, bool] = field(default=(0, False))

    def changed(self, core: Any) -> bool:
        quick = getattr(core, "fault_mark", None)   # a core that can tell its mark without building Faults
        m = quick() if quick is not None else (len(core.faults), core.disabled_by is not None)
        if m != self.mark:
            self.mark = m
            return True
        return False


# --------------------------------------------------------------------------- counts and stalls


def expected_counts(graph: Sequence[Schedule], stop_tick: int, *, blocks: Iterable[str] | None = None,
                    diagnostics_topic: str = "/diagnostics") -> dict[str, int]:
    """Messages per topic of a complete run of ticks 0..stop_tick (every block runs at each tick of
    its grid in [0, stop_tick]); ``blocks``: count only these blocks' outputs (default: all).
    /diagnostics counts the grid samples only (a fault adds one message per block it trips)."""
    if stop_tick < 0:
        raise ValueError(f"stop_tick must be >= 0, got {stop_tick}")
    chosen = None if blocks is None else set(blocks)
    out: dict[str, int] = {}
    for s in graph:
        if chosen is not None and s.block not in chosen:
            continue
        for o in s.outputs:
            out[o.topic] = 1 if o.period == 0 else stop_tick // o.period + 1
        if s.diagnostics:
            out[diagnostics_topic] = out.get(diagnostics_topic, 0) + len(diagnostics_ticks(s, stop_tick))
    return out


def next_step(s: Schedule, last: Mapping[str, int]) -> int:
    """The tick of the block's next step, from the highest stamp of its primary output: a
    feedthrough block published it at its last step; the plant publishes the sensors of tick k
    before its update of k (so update k is the next step once sensors k are out)."""
    k = int(last.get(s.primary, -1))
    if not s.feedthrough:
        return max(k, 0)
    return k + s.period if k >= 0 else 0


def stalled_block(graph: Sequence[Schedule], last: Mapping[str, int]) -> tuple[str, str]:
    """(block, reason): which block a stalled lockstep graph waits for.

    ``last``: the highest stamp (tick) recorded per topic. The first block in update order whose
    next step has all its inputs recorded, but whose output of that step has not been, is the
    stalled one. If every block waits for an input, the one the oldest sample is missing from is
    named with what it waits for.
    """
    producers = {o.topic: s for s in graph for o in s.outputs}
    waiting: list[tuple[int, str, str]] = []
    for ph in update_order(graph):
        s = ph.schedule
        if ph.kind == "output":
            if int(last.get(s.primary, -1)) < 0:
                return s.block, f"published no {s.primary}"
            continue
        k = next_step(s, last)
        need = [(i, i.stamp_for(k)) for i in s.inputs if i.needed_at(k)]
        missing = [(i, t) for i, t in need if int(last.get(i.topic, -1)) < t]
        if not missing:
            out = f"{s.primary} {k + s.output(s.primary).period if not s.feedthrough else k}"
            have = ", ".join(f"{i.topic} {t}" for i, t in need) or "all it needs"
            return s.block, f"has {have} but published no {out}"
        i, t = missing[0]
        src = producers.get(i.topic)
        waiting.append((t, src.block if src is not None else "external", f"the {s.block} waits for {i.topic} {t}"))
    if waiting:
        _, block, why = min(waiting)
        return block, why
    return graph[0].block, "no block is waiting"
