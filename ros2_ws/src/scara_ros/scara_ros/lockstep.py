"""Tick-keyed inbox and the lockstep rule of docs/interfaces.md (ROS-free, testable alone).

A node runs its block at ticks ``first, first + period, ...``. Each input is
sample-and-hold: at tick k the block uses the value stamped ``hold * floor(k / hold)``
of that input (``hold = 1``: the value of tick k itself), and needs it only at ticks with
``k % when == 0``. The block computes tick k as soon as every input needed at k has
arrived, never earlier, and ticks run strictly in order: outputs depend only on inputs
stamped for that sample, never on arrival timing.

Example, the servo driver (period 1): ``Input("sensors", hold=1)`` and
``Input("speed", hold=8, when=5)``: at k = 40 it needs sensors 40 and speed command 40,
at k = 45 sensors 45 and speed command 40.

A message no scheduled tick uses is ignored (``offer`` returns False: e.g. the axis
controller hears every ``/scara/sensors`` but uses every eighth). Values no future tick
can use are dropped after each step, so the inbox stays bounded by how far the
publishers run ahead. A duplicate stamp, a message arriving after the ticks that use it
ran (impossible unless duplicated), or a stamp off the input's hold grid is a lockstep
violation (:class:`LockstepError`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Input", "Lockstep", "LockstepError"]


class LockstepError(RuntimeError):
    """A message broke the lockstep contract (duplicate, stale or off-grid stamp)."""


@dataclass(frozen=True)
class Input:
    """One sample-and-hold input: the value in force at tick k is the one stamped hold*floor(k/hold)."""

    key: str
    hold: int = 1
    when: int = 1

    def __post_init__(self) -> None:
        if self.hold < 1 or self.when < 1:
            raise ValueError(f"input {self.key!r}: hold and when must be >= 1 tick")

    def stamp_for(self, tick: int) -> int:
        return tick - tick % self.hold

    def needed_at(self, tick: int) -> bool:
        return tick % self.when == 0


class Lockstep:
    """Inbox plus the waiting rule for one block.

    ``offer(key, tick, value)`` stores a message; ``pump(step)`` calls
    ``step(tick, inputs)`` for every tick that has become computable, in order, where
    ``inputs`` maps each key needed at that tick to its value. ``last`` (inclusive), if
    given, ends the schedule; ``done`` is then true once it has been computed.
    """

    def __init__(self, inputs: list[Input], *, period: int = 1, first: int = 0, last: int | None = None) -> None:
        if period < 1:
            raise ValueError(f"period must be >= 1 tick, got {period}")
        if first % period:
            raise ValueError(f"first tick {first} is not a multiple of the period {period}")
        keys = [i.key for i in inputs]
        if len(set(keys)) != len(keys):
            raise ValueError(f"duplicate input keys: {keys}")
        self.inputs = {i.key: i for i in inputs}
        self.period = period
        self.next_tick = first
        self.last = last
        self._box: dict[str, dict[int, Any]] = {k: {} for k in keys}
        self.dropped: set[str] = set()

    @property
    def done(self) -> bool:
        return self.last is not None and self.next_tick > self.last

    def pending(self) -> dict[str, list[int]]:
        """Stamps waiting in the inbox, per key (for diagnostics and tests)."""
        return {k: sorted(v) for k, v in self._box.items()}

    def _uses(self, inp: Input, stamp: int) -> tuple[bool, bool]:
        """(used by a tick already computed, used by a tick still to come) of a stamp of ``inp``."""
        past = future = False
        for k in range(stamp, stamp + inp.hold):
            if k % self.period or not inp.needed_at(k) or (self.last is not None and k > self.last):
                continue
            if k < self.next_tick:
                past = True
            else:
                future = True
                break
        return past, future

    def offer(self, key: str, tick: int, value: Any) -> bool:
        """Store the value of input ``key`` stamped ``tick``; False if no tick of the schedule uses it."""
        inp = self.inputs.get(key)
        if inp is None and key in self.dropped:
            return False
        if inp is None:
            raise LockstepError(f"unknown input {key!r} (expected one of {sorted(self.inputs)})")
        if tick < 0 or tick % inp.hold:
            raise LockstepError(f"{key}: stamp tick {tick} is not on its {inp.hold}-tick grid")
        box = self._box[key]
        if tick in box:
            raise LockstepError(f"{key}: duplicate message for tick {tick}")
        past, future = self._uses(inp, tick)
        if not future:
            if past:
                raise LockstepError(f"{key}: message for tick {tick} arrived after the ticks that use it ran")
            return False
        box[tick] = value
        return True

    def drop(self, key: str) -> None:
        """Stop needing input ``key`` at any tick from now on (a watchdog gave up on its stream):
        its stored values are discarded and later messages of it are ignored (``offer`` False)."""
        if key not in self.inputs:
            raise LockstepError(f"unknown input {key!r} (expected one of {sorted(self.inputs)})")
        del self.inputs[key], self._box[key]
        self.dropped.add(key)

    def missing(self, tick: int | None = None) -> list[tuple[str, int]]:
        """(key, stamp) pairs still needed to compute ``tick`` (default: the next tick)."""
        k = self.next_tick if tick is None else tick
        out = []
        for inp in self.inputs.values():
            if inp.needed_at(k):
                s = inp.stamp_for(k)
                if s not in self._box[inp.key]:
                    out.append((inp.key, s))
        return out

    def ready(self) -> bool:
        return not self.done and not self.missing()

    def pump(self, step: Callable[[int, Mapping[str, Any]], None]) -> int:
        """Compute every tick that is ready, in order; return how many ran."""
        n = 0
        while self.ready():
            k = self.next_tick
            values = {
                inp.key: self._box[inp.key][inp.stamp_for(k)] for inp in self.inputs.values() if inp.needed_at(k)
            }
            step(k, values)
            self.next_tick = k + self.period
            self._release(self.next_tick)
            n += 1
        return n

    def _release(self, upcoming: int) -> None:
        for inp in self.inputs.values():
            floor = inp.stamp_for(upcoming)
            box = self._box[inp.key]
            for s in [s for s in box if s < floor]:
                del box[s]
