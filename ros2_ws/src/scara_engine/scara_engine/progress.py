"""A progress bar in simulated time on stderr (no dependency).

Quiet when disabled or when stderr is not a TTY. Redraws at most every 0.2 s of wall
time, so it costs nothing measurable per tick.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``update(sim_s)`` during a run, ``close()`` at the end. ``total_s``: simulated length (s)."""

    WIDTH = 30
    MIN_INTERVAL_S = 0.2

    def __init__(self, total_s: float, *, label: str = "sim", enabled: bool = True,
                 stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = bool(enabled and isatty is not None and isatty())
        self.total_s = max(float(total_s), 1e-12)
        self.label = label
        self._t0 = time.perf_counter()
        self._last = -1.0
        self._shown = False

    def update(self, sim_s: float, *, force: bool = False) -> None:
        """Redraw for simulated time ``sim_s`` (rate limited unless ``force``)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.MIN_INTERVAL_S:
            return
        self._last = now
        frac = min(max(sim_s / self.total_s, 0.0), 1.0)
        wall = now - self._t0
        rtf = sim_s / wall if wall > 0 else 0.0
        eta = (self.total_s - sim_s) / rtf if rtf > 0 else float("inf")
        filled = int(round(frac * self.WIDTH))
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        eta_txt = f"{eta:5.1f} s" if eta != float("inf") else "  ? s"
        self.stream.write(f"\r{self.label} [{bar}] {sim_s:7.3f}/{self.total_s:.3f} s sim  "
                          f"{wall:6.1f} s wall  RTF {rtf:5.3f}  ETA {eta_txt}")
        self.stream.flush()
        self._shown = True

    def close(self, sim_s: float | None = None) -> None:
        """Final redraw and newline."""
        if not self.enabled:
            return
        if sim_s is not None:
            self.update(sim_s, force=True)
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
