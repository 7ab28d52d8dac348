"""Wall-clock watchdog of a lockstep node (docs/faults.md, "Watchdogs"). ROS-free, stdlib only.

In strict lockstep simulated time advances only with the commands, so the tick watchdog of the
cores (:class:`scara_common.faults.Watchdog`) can never expire in the graph. This one measures
how long (wall seconds, ``time.monotonic``) the node has been waiting for the command of the
tick it must compute next:

- :meth:`arm` when a command arrives (nothing is watched before the first one: start-up);
- :meth:`watch` after every dispatch with the tick the node waits the command for (``None``:
  not waiting for it, e.g. the command is in and another input is missing); the clock starts
  when that tick changes;
- :meth:`deadline` (monotonic s, or None) bounds the node's ``rcl_wait``; :meth:`check` after a
  wake returns the ``watchdog`` :class:`Fault` once (latched), stamped with the awaited tick.

``timeout_s`` 0 disables it. It never touches the control path: it only decides when a node
gives up on a command stream; a healthy run (hops ~0.2 ms) never comes near the timeout.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from scara_common.faults import UNITS, Fault

__all__ = ["WallWatchdog", "check_timeout", "SERVO_TIMEOUT_S", "PLANT_TIMEOUT_S"]

#: Defaults of the nodes' ``watchdog_timeout_s`` (wall s). A healthy hop takes 0.13-0.18 ms and a
#: whole tick of the graph ~3 ms on 2 loaded cores: 2 s is ~1000x that, so a healthy run never
#: trips. The plant's is longer than the servo's so a command stream stopping upstream of the
#: servo (axis, main) is caught by the servo (drive disabled, reported next to the failure)
#: before the power stage gives up on the PWM; a stopped servo trips the plant after 3 s. Both
#: stay below the launcher's stall timeout (5 s), so the trip is recorded before the run stops.
SERVO_TIMEOUT_S = 2.0
PLANT_TIMEOUT_S = 3.0


def check_timeout(v: float) -> str | None:
    """Node parameter check of ``watchdog_timeout_s``: the reason it is refused, or None."""
    return None if math.isfinite(v) and v >= 0 else f"must be a finite number >= 0 s (0 disables), got {v}"


class WallWatchdog:
    """Missing-command detector on the wall clock for unit ``unit`` (``what``: the command's name)."""

    def __init__(self, timeout_s: float, unit: str, *, what: str = "command",
                 clock: Callable[[], float] = time.monotonic) -> None:
        reason = check_timeout(float(timeout_s))
        if reason:
            raise ValueError(f"timeout_s {reason}")
        if unit not in UNITS:
            raise ValueError(f"unit must be one of {UNITS}, got {unit!r}")
        self.timeout_s = float(timeout_s)
        self.unit, self.what = unit, what
        self._clock = clock
        self.armed = False
        self.expired = False
        self.tick: int | None = None      # the tick whose command is awaited
        self._since = 0.0                 # monotonic s when that wait began

    @property
    def enabled(self) -> bool:
        return self.timeout_s > 0

    def arm(self) -> None:
        """A command arrived: from now on a missing one counts."""
        self.armed = True

    def watch(self, tick: int | None) -> None:
        """The node now waits for the command of ``tick`` (None: for none)."""
        if tick != self.tick:
            self.tick = tick
            self._since = self._clock()

    def deadline(self) -> float | None:
        """Monotonic time (s) the watchdog expires at, None when it is not running."""
        if not self.enabled or not self.armed or self.expired or self.tick is None:
            return None
        return self._since + self.timeout_s

    def check(self, now: float | None = None) -> Fault | None:
        """The watchdog fault if the awaited command is over ``timeout_s`` late (once), else None."""
        d = self.deadline()
        if d is None:
            return None
        now = self._clock() if now is None else now
        if now < d:
            return None
        self.expired = True
        key = self.what.replace(" ", "_").replace("/", "")
        return Fault(int(self.tick), self.unit, None, "watchdog", (  # type: ignore[arg-type]
            (f"{key}_wait_s", f"{now - self._since:.3f}"),
            ("timeout_s", f"{self.timeout_s:g}"),
            ("waiting_for_tick", str(self.tick)),
        ))
